"""Every benchmark in one table: what ``uv run python benchmarks/run_all.py`` prints.

Rows: env physics vs raw MuJoCo for v0 and v1 (``env_step.py``; free, contact and task
phases together), online feasibility p99 and batch labelling throughput
(``feasibility_latency.py``), policy step p99 and policy training time (``policy_step.py``),
and the wall time per cell of a finished study (``--study S``, read from the cells' own
timings; skipped without one).

    uv run python benchmarks/run_all.py [--models outputs/dynamics/peg] [--study outputs/study]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import env_step
import feasibility_latency
import numpy as np
import policy_step
import torch

from fabco_dynamics.models import DynamicsModels
from fabco_policies.training import train_policy

# env_step, feasibility_latency and policy_step are the sibling benchmarks: a script's folder
# is sys.path[0].


def study_cell_times(root: Path) -> dict[str, float]:
    """Mean wall time (s) per cell of each stage of the study at ``root``."""
    times: dict[str, list[float]] = {}
    for path in (root / "cells").glob("*/*/*.json"):
        elapsed = json.loads(path.read_text()).get("elapsed_s")
        if elapsed is not None:
            times.setdefault(path.parent.parent.name, []).append(elapsed)
    return {stage: float(np.mean(v)) for stage, v in sorted(times.items())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", help="trained dynamics models (default: untrained, same size)")
    parser.add_argument("--study", type=Path, help="a finished study folder")
    args = parser.parse_args()
    rows: list[tuple[str, str, str]] = []
    for env_id, target in (
        ("fabco/PegInsertion-v0", ">= 0.7"),
        ("fabco/CircleTracing-v0", ">= 0.7"),
        ("fabco/PegInsertionArm-v0", ">= 0.5"),
        ("fabco/CircleTracingArm-v0", ">= 0.5"),
    ):
        wrapped, raw = env_step.measure(env_id, 1200)
        rows.append((f"env / raw mj_step, {env_id}", f"{wrapped / raw:.2f}", target))
    models = (
        DynamicsModels.from_pretrained(args.models)
        if args.models
        else feasibility_latency.untrained_models("fabco/PegInsertion-v0")
    )
    _, p99, _, _ = feasibility_latency.online_latency(models, 5000)
    rows.append(("online feasibility p99", f"{p99:.3f} ms", "<= 0.5 ms"))
    rate = feasibility_latency.batch_throughput(models, 200_000)
    rows.append(("batch labelling", f"{rate:,.0f} frames/s", ">= 100k"))
    torch.set_num_threads(1)
    step_ms = policy_step.step_latency(5000) * 1e3
    rows.append(
        ("policy step p99 (with ensembling)", f"{np.percentile(step_ms, 99):.3f} ms", "<= 0.3 ms")
    )
    torch.set_num_threads(2)
    start = time.perf_counter()
    train_policy(policy_step.synthetic_demos(30, 200), progress=False)
    rows.append(
        ("policy training, 30 x 200 steps", f"{time.perf_counter() - start:.1f} s", "< 2 min")
    )
    if args.study is not None:
        for stage, seconds in study_cell_times(args.study).items():
            rows.append((f"study cell wall time: {stage}", f"{seconds:.1f} s", ""))
    width = max(len(r[0]) for r in rows)
    print(f"{'benchmark':<{width}}  {'figure':>18}  {'target':>10}")
    for name, figure, target in rows:
        print(f"{name:<{width}}  {figure:>18}  {target:>10}")


if __name__ == "__main__":
    main()
