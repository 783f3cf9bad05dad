"""How fast does one study population run? Wall time per stage, cells per second, peak memory.

Runs one population (``--tasks``, the full budgets, or ``--quick``'s) into a fresh folder with
``fabco_study.runner.run_stages``, as ``fabco-study`` does, and records per stage: the cells,
the stage's wall time (s), cells per second, the summed and the longest cell time
(``elapsed_s`` of the cells' JSON, s) and, per task, the same. Peak memory: the largest
resident set (MiB) of this process (inline cells) and of the largest worker process
(``RUSAGE_CHILDREN``: the pool's workers, reaped when the runner closes). Printed and
written as JSON (``--output``).

    python benchmarks/study_throughput.py --tasks peg,circle --workers 2 \\
        --output results/study_throughput_v0.json
    python benchmarks/study_throughput.py --tasks peg,circle --workers 2 --quick
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from fabco_pipelines.provenance import write_results
from fabco_study.cells import STAGES, read_result, study_cells
from fabco_study.config import TASKS, StudyConfig
from fabco_study.runner import EXECUTORS, run_stages


def _mib(kib: int) -> float:
    return kib / 1024.0  # ru_maxrss is in KiB on Linux


def measure(config: StudyConfig, root: Path, workers: int, executor: str) -> dict:
    """Run ``config``'s population in ``root``; the figures per stage and in all."""
    start = time.perf_counter()
    stage_times: dict[str, float] = {}
    ran = run_stages(config, root, workers=workers, executor=executor, progress=False,
                     stage_times=stage_times)  # fmt: skip
    total = time.perf_counter() - start
    cells = study_cells(config)
    stages: dict[str, dict] = {}
    for stage in STAGES:
        wall = stage_times[stage]
        per_task: dict[str, list[float]] = defaultdict(list)
        for cell in cells[stage]:
            per_task[cell.task].append(read_result(cell, root)["elapsed_s"])
        elapsed = [t for times in per_task.values() for t in times]
        stages[stage] = {
            "cells": ran[stage],
            "wall_s": wall,
            "cells_per_s": ran[stage] / wall,
            "cell_s_sum": sum(elapsed),
            "cell_s_max": max(elapsed),
            "per_task": {
                task: {"cells": len(times), "cell_s_sum": sum(times), "cell_s_max": max(times)}
                for task, times in per_task.items()
            },
        }
        print(
            f"{stage:<12} {ran[stage]:4d} cells in {wall:7.1f} s "
            f"({ran[stage] / wall:5.2f} cells/s); cells summed {sum(elapsed):7.1f} s, "
            f"longest {max(elapsed):6.1f} s"
        )
    return {
        "wall_s": total,
        "cells": sum(ran.values()),
        "stages": stages,
        "peak_rss_mib": {
            "driver": _mib(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss),
            "largest_worker": _mib(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss),
        },
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="peg,circle", help=f"comma list of {', '.join(TASKS)}")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--executor", choices=EXECUTORS, default="process")
    parser.add_argument("--quick", action="store_true", help="the quick study's budgets")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, help="JSON file to write")
    args = parser.parse_args(argv)
    tasks = tuple(t for t in args.tasks.split(",") if t)
    preset = StudyConfig.quick if args.quick else StudyConfig.full
    try:
        config = preset(tasks=tasks, seed=args.seed)
    except ValueError as err:
        parser.error(str(err))
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.output is not None and args.output.is_dir():
        parser.error(f"--output {args.output} is a folder, not a file")
    with tempfile.TemporaryDirectory(prefix="fabco-throughput-") as tmp:
        figures = measure(config, Path(tmp), args.workers, args.executor)
    print(
        f"population: {figures['cells']} cells in {figures['wall_s'] / 60:.1f} min; peak RSS "
        f"driver {figures['peak_rss_mib']['driver']:.0f} MiB, largest worker "
        f"{figures['peak_rss_mib']['largest_worker']:.0f} MiB"
    )
    if args.output is not None:
        result = {
            "tasks": list(tasks),
            "budgets": "quick" if args.quick else "full",
            "subjects": config.subjects,
            "workers": args.workers,
            "executor": args.executor,
            **figures,
        }
        write_results(args.output, result, "benchmarks/study_throughput.py", argv)


if __name__ == "__main__":
    main()
