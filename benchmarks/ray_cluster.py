"""The quick study on a two-node Ray cluster against the process executor, from the CLI.

Starts a real local Ray cluster (``ray.cluster_utils.Cluster``: a head and a worker node on
this machine, ``--cpus-per-node`` CPUs each, separate raylets and object stores), runs
``fabco-study --quick --executor ray --ray-address ADDRESS`` on it and ``fabco-study --quick
--workers 2`` (process executor) into another folder, and compares every cell's JSON
(floats within 1e-9 relative, wall times left out) and the list of files. Prints and writes
(``--output``) the wall time of each (s), the cells, whether they are equal and the largest
relative difference.

    python benchmarks/ray_cluster.py --tasks peg,circle --output results/ray_cluster.json
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from ray.cluster_utils import Cluster

from fabco_pipelines.provenance import write_results

WALL_TIMES = {"elapsed_s", "timing_s", "train_time_s", "eval_s", "eval_ep_s"}
"""Keys of cell results that hold wall times."""
STUDY = str(Path(sys.executable).parent / "fabco-study")


def _differences(a: Any, b: Any, where: str, out: dict[str, float | str]) -> None:
    """Relative differences of floats (and unequal other values) between two results."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in a.keys() | b.keys():
            if key not in WALL_TIMES:
                _differences(a.get(key), b.get(key), f"{where}.{key}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _differences(x, y, f"{where}[{i}]", out)
    elif isinstance(a, float) and isinstance(b, float):
        scale = max(abs(a), abs(b))
        if a != b and not math.isclose(a, b, rel_tol=0.0, abs_tol=1e-12):
            out[where] = abs(a - b) / scale
    elif a != b:
        out[where] = f"{a!r} != {b!r}"


def compare(ray_root: Path, local_root: Path) -> dict[str, Any]:
    """Every cell JSON of the two study folders, paths made the same."""
    diffs: dict[str, float | str] = {}
    cells = sorted(p.relative_to(ray_root) for p in (ray_root / "cells").rglob("*.json"))
    local_cells = sorted(p.relative_to(local_root) for p in (local_root / "cells").rglob("*.json"))
    for name in cells:
        if not (local_root / name).is_file():
            continue
        local = (local_root / name).read_text().replace(str(local_root), str(ray_root))
        _differences(json.loads((ray_root / name).read_text()), json.loads(local), str(name), diffs)
    files = {p.relative_to(ray_root) for p in ray_root.rglob("*") if p.is_file()}
    local_files = {p.relative_to(local_root) for p in local_root.rglob("*") if p.is_file()}
    relative = [d for d in diffs.values() if isinstance(d, float)]
    return {
        "cells": len(cells),
        "same_cells": cells == local_cells,
        "same_files": files == local_files,
        "differences": len(diffs),
        "within_1e-9": all(isinstance(d, float) and d <= 1e-9 for d in diffs.values()),
        "largest_relative_difference": max(relative, default=0.0),
        "examples": dict(list(diffs.items())[:10]),
    }


def run(argv: list[str]) -> float:
    """Run a command (its output shown); its wall time (s)."""
    start = time.perf_counter()
    subprocess.run(argv, check=True)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="peg,circle", help="the study's --tasks")
    parser.add_argument("--cpus-per-node", type=int, default=1)
    parser.add_argument("--output", type=Path, help="JSON file to write")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cluster = Cluster(
            initialize_head=True,
            head_node_args={"num_cpus": args.cpus_per_node, "include_dashboard": False},
        )
        try:
            cluster.add_node(num_cpus=args.cpus_per_node)
            cluster.wait_for_nodes()
            common = ["--quick", "--tasks", args.tasks, "--no-progress"]
            ray_root, local_root = Path(tmp) / "ray", Path(tmp) / "process"
            ray_s = run([STUDY, *common, "--executor", "ray", "--ray-address", cluster.address,
                         "--output-dir", str(ray_root)])  # fmt: skip
        finally:
            cluster.shutdown()
        local_s = run([STUDY, *common, "--workers", "2", "--output-dir", str(local_root)])
        comparison = compare(ray_root, local_root)
    result = {
        "tasks": args.tasks,
        "nodes": 2,
        "cpus_per_node": args.cpus_per_node,
        "ray_cluster_wall_s": ray_s,
        "process_workers_2_wall_s": local_s,
        **comparison,
    }
    print(json.dumps(result, indent=2))
    if args.output is not None:
        write_results(args.output, result, "benchmarks/ray_cluster.py", argv)


if __name__ == "__main__":
    main()
