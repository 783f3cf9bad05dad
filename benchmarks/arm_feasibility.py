"""The feasibility estimators on the arm's held-out sets, against the amount of robot data.

For each v1 task: robot data are recorded once (``--references`` at most, seed 0; the first N
references are the set of size N), held-out evaluation sets are built from separate robot
episodes (``--test-episodes``, seed 1000) by :func:`fabco_policies.arm_evaluation.
arm_evaluation_sets`, and for each N dynamics models are trained (``--epochs``, seed 0) and
scored with three estimators sharing the same networks: ``paper`` (the paper's formula, one
sigma_f), ``fabco`` (box and norm priors, the v0 default) and ``kinematic`` (the arm's
model, the v1 default). Prints, per N and estimator, each set's median f_t, weight-0 and
vibration shares and AUROC against the feasible set, and the FDM's held-out next-pose error.
``--active-sizes`` adds the active robot-data option
(:mod:`fabco_policies.active_robot_data`) at those sizes for the first task, after the
passive runs. ``--output`` writes everything as JSON, ``--figure`` draws AUROC and FDM error
against N.

    uv run python benchmarks/arm_feasibility.py --sizes 10 20 50 100 200 --epochs 40 \\
        --active-sizes 10 20 50 100 --output results/arm_feasibility.json \\
        --figure docs/figures/arm_data_efficiency.png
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
from fabco_envs.robot_data import robot_data_episodes
from fabco_policies.active_robot_data import active_robot_data
from fabco_policies.arm_evaluation import ARM_SETS, arm_evaluation_sets, evaluate_arm_feasibility
from fabco_policies.dynamics import DynamicsModels
from fabco_policies.dynamics_evaluation import model_errors
from fabco_policies.dynamics_training import paper_sigma_f, split_episodes, train_dynamics

ESTIMATORS = ("paper", "fabco", "kinematic")
TASKS = {"peg": "fabco/PegInsertion-v1", "circle": "fabco/CircleTracing-v1"}


def score(
    models: DynamicsModels, episodes: list, sets: dict, test: list, seed: int
) -> dict[str, Any]:
    """Figures of the three estimators on ``sets`` and the FDM error on ``test``."""
    calibration = [episodes[i] for i in split_episodes(len(episodes), seed).calibration]
    variants = {
        "paper": models.with_estimator("paper", paper_sigma_f(models, calibration)),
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

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for task, runs in results.items():
        for mode, by_size in runs.items():
            sizes = sorted(int(n) for n in by_size)
            style = "-" if mode == "passive" else "--"
            for estimator in ESTIMATORS:
                auroc = [by_size[str(n)]["estimators"][estimator]["auroc_all"] for n in sizes]
                axes[0].plot(sizes, auroc, style, marker="o", label=f"{task} {estimator} {mode}")
            mae = [np.mean(by_size[str(n)]["fdm_next_pose_mae_mm"]) for n in sizes]
            axes[1].plot(sizes, mae, style, marker="o", label=f"{task} {mode}")
    axes[0].set(xscale="log", xlabel="robot references", ylabel="AUROC, all infeasible sets")
    axes[1].set(xscale="log", xlabel="robot references", ylabel="FDM next-pose MAE (mm, xyz)")
    axes[0].legend(fontsize=6)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def _write(path: Path | None, results: dict[str, Any]) -> None:
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=1))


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
    args = parser.parse_args()
    torch.set_num_threads(1)
    results: dict[str, Any] = {}
    held_out = {}
    for name in args.tasks:
        task = TASKS[name]
        start = time.perf_counter()
        test = list(robot_data_episodes(task, args.test_episodes, seed=1000))
        sets = arm_evaluation_sets(task, test, seed=args.seed)
        held_out[name] = (test, sets)
        episodes = list(robot_data_episodes(task, max(args.sizes), seed=args.seed))
        print(f"{task}: data and sets in {time.perf_counter() - start:.0f} s", flush=True)
        results[name] = {"passive": {}}
        for size in args.sizes:
            start = time.perf_counter()
            subset = episodes[:size]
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
    if args.figure:
        figure(results, args.figure)


if __name__ == "__main__":
    main()
