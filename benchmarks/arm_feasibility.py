"""The feasibility estimators on the arm's held-out sets, against the amount of robot data.

For each v1 task: robot references are recorded as the sizes need them (seed 0; the first N
references are the set of size N; sizes run in the order given, every task at one size
before the next size, so the first sizes' cells come first), held-out evaluation sets are
built once per task from separate robot
episodes (``--test-episodes``, seed 1000) by :func:`fabco_policies.arm_evaluation.
arm_evaluation_sets`, and for each N dynamics models are trained (``--epochs``, seed 0) and
scored with three estimators sharing the same networks: ``paper`` (the paper's formula, one
sigma_f), ``fabco`` (box and norm priors, the v0 default) and ``kinematic`` (the arm's
model, the v1 default). Prints, per N and estimator, each set's median f_t, weight-0 and
vibration shares and AUROC against the feasible set, and the FDM's held-out next-pose error;
then the full table (docs/arm_feasibility.md) and the README's short one.
``--active-sizes`` adds the active robot-data option
(:mod:`fabco_policies.active_robot_data`) at those sizes for the first task, after the
passive runs. ``--output`` writes everything as JSON, ``--figure`` draws AUROC and FDM error
against N.

    uv run python benchmarks/arm_feasibility.py --sizes 20 200 10 50 100 --epochs 40 \\
        --output results/arm_feasibility.json --figure docs/figures/arm_data_efficiency.png
    uv run python benchmarks/arm_feasibility.py --from-json results/arm_feasibility.json
    # replicates: --seed 1 to 4 (robot data, training and the sets' draws), the comparison
    uv run python benchmarks/arm_feasibility.py --sizes 20 200 --seed 1 \\
        --output results/arm_feasibility_seed1.json
    uv run python benchmarks/arm_feasibility.py --from-json results/arm_feasibility.json \\
        results/arm_feasibility_seed1.json results/arm_feasibility_seed2.json \\
        results/arm_feasibility_seed3.json results/arm_feasibility_seed4.json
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
from fabco_policies.dynamics_training import (
    DynamicsTrainingConfig,
    paper_sigma_f,
    split_episodes,
    train_dynamics,
)

ESTIMATORS = ("paper", "fabco", "kinematic")
TASKS = {"peg": "fabco/PegInsertion-v1", "circle": "fabco/CircleTracing-v1"}


def score(
    models: DynamicsModels, episodes: list, sets: dict, test: list, seed: int
) -> dict[str, Any]:
    """Figures of the three estimators on ``sets`` and the FDM error on ``test``."""
    calibration = [episodes[i] for i in split_episodes(len(episodes), seed).calibration]
    variants = {
        "paper": models.with_estimator(
            "paper",
            paper_sigma_f(models, calibration, DynamicsTrainingConfig.calibration_noise, seed),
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
                worst = [min(f[s]["auroc"] for s in SHORT if "auroc" in f[s]) for f in figures]
                flagged = [
                    min(1 - f[s]["weight_one_share"] for s in SHORT if f[s].get("steps"))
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


SHORT = {
    "overspeed_2x": "2x speed",
    "past_reach_50mm": "50 mm past reach",
    "unreachable_orientation": "unreachable orientation",
    "singular_fast": "fast near singularity",
    "joint_limit": "joint past limit",
}


def markdown(results: dict[str, Any]) -> str:
    """The README tables: per task, mode and N, the AUROC of each infeasible set and the
    feasible set's figures per estimator, and the FDM error."""
    lines = [
        "| task | data | N | estimator | feasible: median f_t / weight 0 / vibration | "
        + " | ".join(f"{v}: AUROC (median f_t)" for v in SHORT.values())
        + " | FDM MAE x/y/z (mm) |",
        "|" + "---|" * (6 + len(SHORT)),
    ]
    for task, runs in results.items():
        for mode, by_size in runs.items():
            for size in sorted(by_size, key=int):
                result = by_size[size]
                mae = "/".join(f"{v:.2f}" for v in result["fdm_next_pose_mae_mm"])
                for estimator in ESTIMATORS:
                    figures = result["estimators"][estimator]
                    f = figures["feasible"]
                    cells = [
                        f"{figures[n]['auroc']:.3f} ({figures[n]['median_f']:.2f})"
                        if figures[n].get("steps")
                        else "-"
                        for n in SHORT
                    ]
                    lines.append(
                        f"| {task} | {mode} | {size} | {estimator} | {f['median_f']:.3f} / "
                        f"{1 - f['weight_one_share']:.1%} / {f['vibration_share']:.1%} | "
                        + " | ".join(cells)
                        + f" | {mae} |"
                    )
    return "\n".join(lines)


def summary_markdown(results: dict[str, Any]) -> str:
    """The README's short table: per N and data mode, each estimator's lowest AUROC over the
    infeasible sets, its share of feasible steps at weight 0, and the FDM's error, per task."""
    tasks = list(results)
    header = "| data | N | " + " | ".join(
        f"{t}: lowest AUROC paper / fabco / kinematic | {t}: feasible weight 0, fabco / "
        f"kinematic | {t}: FDM MAE (mm)"
        for t in tasks
    )
    lines = [header + " |", "|" + "---|" * (2 + 3 * len(tasks))]
    modes = sorted({m for t in tasks for m in results[t]}, key=["passive", "active"].index)
    for mode in modes:
        sizes = sorted({int(n) for t in tasks for n in results[t].get(mode, {})})
        for size in sizes:
            cells = []
            for task in tasks:
                result = results[task].get(mode, {}).get(str(size))
                if result is None:
                    cells += ["-", "-", "-"]
                    continue
                figures = result["estimators"]
                lowest = [
                    min(figures[e][s]["auroc"] for s in SHORT if "auroc" in figures[e][s])
                    for e in ESTIMATORS
                ]
                zero = [
                    1 - figures[e]["feasible"]["weight_one_share"] for e in ("fabco", "kinematic")
                ]
                cells += [
                    " / ".join(f"{v:.3f}" for v in lowest),
                    " / ".join(f"{v:.1%}" for v in zero),
                    f"{np.mean(result['fdm_next_pose_mae_mm']):.2f}",
                ]
            lines.append(f"| {mode} | {size} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replicate_markdown(runs: dict[str, dict[str, Any]], few: int = 20, many: int = 200) -> str:
    """The issue's comparison per replicate (``runs``: name -> a saved ``--output``, e.g. one
    per ``--seed``): kinematic with ``few`` passive references against fabco with ``many``,
    per task: the feasible set's median f_t, weight-0 and vibration shares, and the lowest
    AUROC over the infeasible sets."""
    lines = [
        f"| run | task | feasible median f_t: kinematic@{few} / fabco@{many} | weight 0 | "
        f"vibration | lowest AUROC: kinematic@{few} / fabco@{many} |",
        "|---|---|---|---|---|---|",
    ]
    for run, results in runs.items():
        for task, modes in results.items():
            passive = modes.get("passive", {})
            if str(few) not in passive or str(many) not in passive:
                continue
            pair = [
                passive[str(few)]["estimators"]["kinematic"],
                passive[str(many)]["estimators"]["fabco"],
            ]
            feasible = [p["feasible"] for p in pair]
            lowest = [min(p[s]["auroc"] for s in SHORT if "auroc" in p[s]) for p in pair]
            lines.append(
                f"| {run} | {task} | "
                + " | ".join(
                    " / ".join(fmt.format(v) for v in values)
                    for fmt, values in (
                        ("{:.3f}", [f["median_f"] for f in feasible]),
                        ("{:.1%}", [1 - f["weight_one_share"] for f in feasible]),
                        ("{:.1%}", [f["vibration_share"] for f in feasible]),
                        ("{:.3f}", lowest),
                    )
                )
                + " |"
            )
    return "\n".join(lines)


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
    parser.add_argument(
        "--from-json",
        type=Path,
        nargs="+",
        help="print the tables (and figure) of a saved --output; of several (one per --seed, "
        "say), the comparison of kinematic at 20 references with fabco at 200 in each",
    )
    args = parser.parse_args()
    if args.from_json and len(args.from_json) > 1:
        runs = {str(path): json.loads(path.read_text()) for path in args.from_json}
        print(replicate_markdown(runs))
        return
    if args.from_json:
        results = json.loads(args.from_json[0].read_text())
        print(markdown(results))
        print()
        print(summary_markdown(results))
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
    print(markdown(results))
    print()
    print(summary_markdown(results))
    if args.figure:
        figure(results, args.figure)


if __name__ == "__main__":
    main()
