"""Does the estimator call feasible what the env lets the robot do, on both robots?

For each task (v0 tool point and v1 arm, peg and circle): dynamics models trained as
``train.py dynamics --env ENV --episodes N`` trains them (``--episodes``, default 20, the
smallest amount of robot data the docs give; or ``--models ENV=DIR``), then

- **executed-motion ground truth** (:mod:`fabco_dynamics.executed_motions`): candidate
  motions of every kind (translations and rotations at 0.5-2.2x the speed limits, exits
  past the workspace) executed on the task's env, which decides whether the robot could do
  each; the estimator scores the motions' poses alone, exact and with 0.3 mm of
  motion-capture noise (at the models' calibration for it). AUROC per kind;
- **feasible demonstrations with capture noise**: the demonstration families of
  :mod:`fabco_demonstrators.families` (0.3 mm noise; the v1 tasks take the same paths),
  scored at the models' 0.3 mm calibration: the share of steps at weight 1 (f_t >= kappa);
- **the held-out infeasible sets** of the models' report (over-speed and excursion; on the
  arm also past reach, unreachable orientation, near a singularity, past a joint's range;
  :mod:`fabco_dynamics.evaluation`, :mod:`fabco_dynamics.arm_sets`), with
  the same 0.3 mm noise on every pose: AUROC of each against the noisy feasible robot data.

Printed and written as JSON (``--output``).

    python benchmarks/executed_motions.py --output results/executed_motions.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

import fabco_envs  # noqa: F401  (registers the env ids)
from fabco_demonstrators.families import FAMILIES, JITTER, family
from fabco_dynamics.arm_sets import (
    LabelledMotion,
    arm_evaluation_sets,
    evaluate_arm_feasibility,
)
from fabco_dynamics.evaluation import evaluate_feasibility
from fabco_dynamics.executed_motions import (
    MOTION_KINDS,
    candidate_motions,
    execute_all,
    ground_truth_figures,
)
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import noisy_poses, split_episodes
from fabco_envs.tasks import task_spec
from fabco_feasibility.scores import DEFAULT_KAPPA
from fabco_pipelines.provenance import provenance
from fabco_pipelines.workflows import robot_episodes, train_dynamics_models

TASKS = (
    "fabco/PegInsertion-v0",
    "fabco/CircleTracing-v0",
    "fabco/PegInsertionArm-v0",
    "fabco/CircleTracingArm-v0",
)
NOISE = JITTER
"""The motion-capture noise (std, m) of the noisy figures: the families' own."""
FAMILY_SEED = 100
"""The families' demonstration seed (the held-out seed of ``benchmarks/labels.py``)."""


def family_weights(models: DynamicsModels, per_family: int) -> dict[str, float]:
    """Share of steps at weight 1 per family of the task's paths, and over all of them."""
    paths = FAMILIES[models.task.replace("Arm-v0", "-v0")]
    shares, steps = {}, []
    for name in paths:
        demos = family(models.task.replace("Arm-v0", "-v0"), name, per_family, FAMILY_SEED)
        f_t = np.concatenate([r.f_t for r in models.feasibility_many(demos)])
        shares[name] = float(np.mean(f_t >= DEFAULT_KAPPA))
        steps.append(f_t)
    shares["all"] = float(np.mean(np.concatenate(steps) >= DEFAULT_KAPPA))
    return shares


def held_out_sets(models: DynamicsModels, folder: Path, seed: int) -> dict:
    """AUROC of each held-out infeasible set against the feasible robot data, every pose with
    :data:`NOISE` on its position, scored at the models' calibration for it."""
    data = robot_episodes(folder / "robot_data", models.task)
    test = [data[i] for i in split_episodes(len(data), seed).test]
    noisy = noisy_poses([e.poses for e in test], NOISE, seed)
    noisy_test = [replace(e, poses=p) for e, p in zip(test, noisy, strict=True)]
    if models.kinematics is None:
        figures = evaluate_feasibility(models, noisy_test, seed)
        return {
            "overspeed_2x": figures["auroc_overspeed"],
            "excursion_50mm": figures["auroc_excursion"],
        }
    # The noise of every set's motions in one draw, in the sets' order.
    exact = arm_evaluation_sets(models.spec, test, seed)
    noisy = iter(noisy_poses([m.poses for name in exact for m in exact[name]], NOISE, seed))
    sets = {
        name: [LabelledMotion(next(noisy), m.infeasible, m.unlabelled) for m in motions]
        for name, motions in exact.items()
    }
    figures = evaluate_arm_feasibility(models, sets)
    return {name: entry.get("auroc") for name, entry in figures.items() if name != "auroc_all"}


def run_task(task: str, folder: Path, train: bool, episodes: int, per_kind: int, seed: int) -> dict:
    if train:
        train_dynamics_models(task, folder, episodes=episodes, seed=seed, progress=False)
    models = DynamicsModels.from_pretrained(folder)
    motions = candidate_motions(task, per_kind, seed)
    executions = execute_all(task, motions)
    at_noise = models.at_pose_noise(NOISE)
    return {
        "models": {
            "episodes": episodes if train else None,
            "folder": None if train else str(folder),
        },
        "executed_motions": {
            "exact": ground_truth_figures(models, motions, executions, 0.0, seed),
            "noisy": ground_truth_figures(models, motions, executions, NOISE, seed),
        },
        "families_weight_one_share": family_weights(at_noise, per_family=10),
        "held_out_auroc_noisy": held_out_sets(at_noise, folder, seed),
    }


def print_task(task: str, result: dict) -> None:
    print(f"\n{task}")
    for variant, figures in result["executed_motions"].items():
        cells = " ".join(
            f"{kind} {figures[kind]['followed']}/{figures[kind]['motions']} "
            f"AUROC {figures[kind]['auroc']:.3f}"
            if figures[kind]["auroc"] is not None
            else f"{kind} {figures[kind]['followed']}/{figures[kind]['motions']}"
            for kind in MOTION_KINDS
        )
        print(f"  executed motions, {variant}: {cells}; all {figures['auroc']:.3f}")
    weights = result["families_weight_one_share"]
    print(f"  families at 0.3 mm: weight 1 on {weights['all']:.1%} of steps")
    aurocs = ", ".join(
        f"{k} {v:.3f}" for k, v in result["held_out_auroc_noisy"].items() if v is not None
    )
    print(f"  held-out sets at 0.3 mm: {aurocs}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), help="env ids")
    parser.add_argument("--episodes", type=int, default=20, help="robot data of the models")
    parser.add_argument(
        "--models", nargs="*", default=[], metavar="ENV=DIR", help="score these models instead"
    )
    parser.add_argument("--per-kind", type=int, default=40, help="candidate motions per kind")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, help="write the figures as JSON")
    args = parser.parse_args()
    given = dict(item.split("=", 1) for item in args.models)
    for task in [*args.tasks, *given]:
        task_spec(task)  # refuses an unknown id before any work
    torch.set_num_threads(1)
    results = {}
    with tempfile.TemporaryDirectory() as scratch:
        for task in args.tasks:
            folder = Path(given.get(task, Path(scratch) / task.replace("/", "_")))
            results[task] = run_task(
                task, folder, task not in given, args.episodes, args.per_kind, args.seed
            )
            print_task(task, results[task])
    if args.output is not None:
        payload = {
            "per_kind": args.per_kind,
            "seed": args.seed,
            "noise": NOISE,
            "tasks": results,
            "provenance": provenance(),
        }
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(payload, indent=2) + "\n")
        print(f"\nwritten to {args.output}")


if __name__ == "__main__":
    main()
