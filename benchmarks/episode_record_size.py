"""What the ``fabco.episode`` column costs on disk (``docs/decisions/0014``).

Records robot data of the peg task in the env (``--episodes`` tracked references, the
toolkit's writer), and writes demonstrations of the same poses with a demonstration entry as
long as a recorded session's. Then every data file is written again with pyarrow, with the
file's own compression, once as it is and once without the ``fabco.episode`` column, so the
two differ only in that column. Prints and saves the bytes of both and their ratio.

    uv run python benchmarks/episode_record_size.py [--episodes 40] \
        [--output results/episode_record_size.json]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.robot_recording import record_robot_data
from fabco_datasets.schema import EPISODE_RECORD
from fabco_datasets.writer import FabcoDatasetWriter
from fabco_envs import PEG_INSERTION_ID
from fabco_pipelines.provenance import write_results

DEMO_ENTRY = {
    "condition": "visuo-haptic",
    "subject": 3,
    "demonstrator": "sim",
    "population": "default",
    "pose_noise": 0.000114918,
    "sigma_f": [0.0041, 0.0039, 0.0044, 0.031, 0.029, 0.035],
    "kappa": 0.7,
    "gamma": 10,
    "tau": 0.7,
    "aggregation": "min",
    "estimator": "fabco",
    "dynamics": "outputs/study/dynamics/fabco_PegInsertion-v0",
    "workspace_violation": False,
    "obstacle_contact": False,
    "success": True,
    "success_frame": 180,
}
"""A demonstration entry with the keys and sizes ``record_session`` writes."""


def _demonstrations(robot: Path, root: Path) -> Path:
    """The robot data's poses as demonstrations (labels all feasible), one entry each."""
    sidecar = read_sidecar(robot)
    episodes = load_episodes(robot)
    with FabcoDatasetWriter.open(
        root, root.name, "demonstrations", task=sidecar["task"],
        robot_limits=sidecar["robot_limits"], fps=sidecar["fps"],
    ) as writer:  # fmt: skip
        batch = []
        for index, episode in enumerate(episodes):
            n = len(episode["observation.state"])
            frames = {
                "observation.state": episode["observation.state"],
                "observation.environment_state": episode["observation.environment_state"],
                "action": episode["action"],
                "feasibility": np.ones(n),
                "feasibility.pose": np.ones((n, 6)),
                "weight": np.ones(n),
                "haptic.pwm": np.zeros(n),
            }
            batch.append((frames, PEG_INSERTION_ID, DEMO_ENTRY | {"demonstration_index": index}))
        writer.write_episodes(batch)
    return root


def _bytes(root: Path, scratch: Path) -> dict[str, int]:
    """Bytes of ``root``'s data files rewritten with and without the record column."""
    sizes = {"frames": 0, "with_record": 0, "without_record": 0}
    for path in sorted(root.glob("data/*/*.parquet")):
        table = pq.read_table(path)
        compression = pq.ParquetFile(path).metadata.row_group(0).column(0).compression.lower()
        sizes["frames"] += table.num_rows
        for key, written in (("with_record", table), ("without_record",
                             table.drop_columns([EPISODE_RECORD]))):  # fmt: skip
            out = scratch / f"{key}.parquet"
            pq.write_table(written, out, compression=compression)
            sizes[key] += out.stat().st_size
    sizes["ratio"] = sizes["with_record"] / sizes["without_record"]
    return sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--output", type=Path)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        robot = record_robot_data(PEG_INSERTION_ID, tmp / "robot", args.episodes, progress=False)
        demos = _demonstrations(robot, tmp / "demos")
        result = {
            "episodes": args.episodes,
            "robot": _bytes(robot, tmp),
            "demonstrations": _bytes(demos, tmp),
        }
    for kind in ("robot", "demonstrations"):
        r = result[kind]
        print(f"{kind}: {r['frames']} frames, {r['without_record']} B without the record, "
              f"{r['with_record']} B with it ({r['ratio']:.3f}x)")  # fmt: skip
    if args.output:
        write_results(args.output, result, "benchmarks/episode_record_size.py")


if __name__ == "__main__":
    main()
