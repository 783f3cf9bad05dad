"""The feasibility estimators on the arm's held-out sets, against the amount of robot data.

For each v1 task: robot references are recorded as the sizes need them (seed 0; the first N
references are the set of size N; sizes run in the order given, every task at one size
before the next size, so the first sizes' cells come first), held-out evaluation sets are
built once per task from separate robot
episodes (``--test-episodes``, seed 1000) by :func:`fabco_dynamics.arm_sets.
arm_evaluation_sets`, and for each N dynamics models are trained (``--epochs``, seed 0) and
scored with three estimators sharing the same networks: ``paper`` (the paper's formula, one
sigma_f), ``fabco`` (box and norm priors, the v0 default) and ``kinematic`` (the arm's
model, the v1 default). Prints, per N and estimator, each set's median f_t, weight-0 and
vibration shares and AUROC against the feasible set, and the FDM's held-out next-pose error;
then the full table and the summary table of docs/arm_feasibility.md.
``--active-sizes`` adds the active robot-data option
(:mod:`fabco_dynamics.active_data`) at those sizes for the first task, after the
passive runs. ``--output`` writes everything as JSON, ``--figure`` draws AUROC and FDM error
against N.

    uv run python benchmarks/arm_feasibility.py --sizes 20 200 10 50 100 --epochs 40 \\
        --output results/arm_feasibility.json --figure docs/figures/arm_data_efficiency.png
    uv run python benchmarks/arm_feasibility.py --from-json results/arm_feasibility.json
    # replicates: --seed 1 and 2 (robot data, training and the sets' draws), the comparison
    uv run python benchmarks/arm_feasibility.py --sizes 20 200 --seed 1 \\
        --output results/arm_feasibility_seed1.json
    uv run python benchmarks/arm_feasibility.py --from-json results/arm_feasibility.json \\
        results/arm_feasibility_seed1.json results/arm_feasibility_seed2.json

The tables of ``docs/arm_feasibility.md`` are generated from these JSON files
(:mod:`fabco_pipelines.results_tables`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

import fabco_envs  # noqa: F401  (registers the env ids)
from fabco_dynamics.active_data import active_robot_data
from fabco_dynamics.arm_sets import ARM_SETS, arm_evaluation_sets, evaluate_arm_feasibility
from fabco_dynamics.evaluation import model_errors
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import (
    paper_sigma_f,
    split_episodes,
    train_dynamics,
)
from fabco_envs.robot_episodes import robot_data_episodes
from fabco_pipelines.provenance import provenance
from fabco_pipelines.results_tables import ARM_SETS as ARM_TABLE_SETS
from fabco_pipelines.results_tables import arm_data_efficiency, arm_replicates, arm_summary

ESTIMATORS = ("paper", "fabco", "kinematic")
TASKS = {"peg": "fabco/PegInsertionArm-v0", "circle": "fabco/CircleTracingArm-v0"}


def score(
    models: DynamicsModels, episodes: list, sets: dict, test: list, seed: int
) -> dict[str, Any]:
    """Figures of the three estimators on ``sets`` and the FDM error on ``test``."""
    calibration = [episodes[i] for i in split_episodes(len(episodes), seed).calibration]
    variants = {
        "paper": models.with_estimator(
            "paper",
            paper_sigma_f(models, calibration, seed=seed),
        ),
        "fabco": models.with_estimator("fabco", models.sigma_f),
        "kinematic": models.with_estimator("kinematic", models.sigma_f),
    }
    errors = model_errors(models, test)["fdm_next_pose_mae"]
    return {
        "fdm_next_pose_mae_mm": [errors[a] for a in "xyz"],
        "estimators": {n: evaluate_arm_feasibility(m, sets) for n, m in variants.items()},
    }


def print_table(task: str, size: int, result: dict[str, Any], label: str = "") -> None:
    mae = "/".join(f"{v:.2f}" for v in result["fdm_next_pose_mae_mm"])
    print(f"\n{task} {label}N={size} references; FDM next-pose MAE x/y/z {mae} mm", flush=True)
    print(f"{'set':25s} " + " ".join(f"{e:>29s}" for e in ESTIMATORS))
    print(f"{'':25s} " + " ".join(f"{'med f / w0 / vib / AUROC':>29s}" for _ in ESTIMATORS))
    for name in ARM_SETS:
        cells = []
        for estimator in ESTIMATORS:
            entry = result["estimators"][estimator][name]
            if not entry.get("steps"):
                cells.append(f"{'(empty)':>29s}")
                continue
            auroc = f"{entry['auroc']:.3f}" if "auroc" in entry else "  -  "
            cells.append(
                f"{entry['median_f']:6.3f} / {1 - entry['weight_one_share']:5.1%} / "
                f"{entry['vibration_share']:5.1%} / {auroc}"
            )
        steps = result["estimators"]["kinematic"][name].get("steps", 0)
        print(f"{name + f' ({steps})':25s} " + " ".join(f"{c:>29s}" for c in cells))


def figure(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    for task, runs in results.items():
        for mode, by_size in runs.items():
            sizes = sorted(int(n) for n in by_size)
            style = "-" if mode == "passive" else "--"
            for estimator in ESTIMATORS:
                figures = [by_size[str(n)]["estimators"][estimator] for n in sizes]
                worst = [
                    min(f[s]["auroc"] for s in ARM_TABLE_SETS if "auroc" in f[s]) for f in figures
                ]
                flagged = [
                    min(1 - f[s]["weight_one_share"] for s in ARM_TABLE_SETS if f[s].get("steps"))
                    for f in figures
                ]
                label = f"{task} {estimator} {mode}"
                axes[0].plot(sizes, worst, style, marker="o", label=label)
                axes[1].plot(sizes, flagged, style, marker="o", label=label)
            mae = [np.mean(by_size[str(n)]["fdm_next_pose_mae_mm"]) for n in sizes]
            axes[2].plot(sizes, mae, style, marker="o", label=f"{task} {mode}")
    axes[0].set(xscale="log", xlabel="robot references", ylabel="AUROC, worst infeasible set")
    axes[1].set(
        xscale="log", xlabel="robot references", ylabel="weight-0 share, worst infeasible set"
    )
    axes[2].set(xscale="log", xlabel="robot references", ylabel="FDM next-pose MAE (mm, xyz)")
    axes[0].legend(fontsize=6)
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def _write(path: Path | None, results: dict[str, Any]) -> None:
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {"tasks": results, "provenance": provenance()}
        path.write_text(json.dumps(payload, indent=1) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--sizes", nargs="+", type=int, default=[10, 20, 50, 100, 200])
    parser.add_argument("--epochs", type=int, default=40, help="training epochs per model")
    parser.add_argument("--test-episodes", type=int, default=20)
    parser.add_argument(
        "--active-sizes", nargs="*", type=int, default=[], help="sizes of the active option"
    )
    parser.add_argument("--active-pool", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path)
    parser.add_argument("--figure", type=Path)
    parser.add_argument(
        "--from-json",
        type=Path,
        nargs="+",
        help="print the tables (and figure) of a saved --output; of several (one per --seed, "
        "say), the comparison of kinematic at 20 references with fabco at 200 in each",
    )
    args = parser.parse_args()
    if args.from_json and len(args.from_json) > 1:
        runs = {str(path): json.loads(path.read_text())["tasks"] for path in args.from_json}
        print(arm_replicates(runs))
        return
    if args.from_json:
        results = json.loads(args.from_json[0].read_text())["tasks"]
        print(arm_data_efficiency(results))
        print()
        print(arm_summary(results))
        if args.figure:
            figure(results, args.figure)
        return
    torch.set_num_threads(1)
    results: dict[str, Any] = {name: {"passive": {}} for name in args.tasks}
    held_out, episodes = {}, {}
    # Sizes outer, tasks inner, in the order given: the first sizes' cells come first; the
    # robot references are recorded as the sizes need them (reference i is the same draw
    # whichever run records it).
    for size in args.sizes:
        for name in args.tasks:
            task = TASKS[name]
            start = time.perf_counter()
            if name not in held_out:
                test = list(robot_data_episodes(task, args.test_episodes, seed=1000))
                held_out[name] = (test, arm_evaluation_sets(task, test, seed=args.seed))
                print(f"{task}: held-out sets in {time.perf_counter() - start:.0f} s", flush=True)
            test, sets = held_out[name]
            recorded = episodes.setdefault(name, [])
            recorded += robot_data_episodes(task, size, seed=args.seed, start=len(recorded))
            subset = recorded[:size]
            models = train_dynamics(
                subset, task, epochs=args.epochs, seed=args.seed, progress=False
            ).models
            result = score(models, subset, sets, test, args.seed)
            result["seconds"] = time.perf_counter() - start
            results[name]["passive"][str(size)] = result
            print_table(task, size, result)
            _write(args.output, results)
    if args.active_sizes:
        name = args.tasks[0]
        task, (test, sets) = TASKS[name], held_out[name]
        results[name]["active"] = {}
        rounds = active_robot_data(
            task, args.active_sizes, pool=args.active_pool, epochs=args.epochs, seed=args.seed
        )
        for size, round_ in zip(args.active_sizes, rounds, strict=True):
            result = score(round_.models, round_.episodes, sets, test, args.seed)
            result["references"] = round_.indices
            results[name]["active"][str(size)] = result
            print_table(task, size, result, label="active ")
            _write(args.output, results)
    print(arm_data_efficiency(results))
    print()
    print(arm_summary(results))
    if args.figure:
        figure(results, args.figure)


if __name__ == "__main__":
    main()
