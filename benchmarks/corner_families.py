"""Do policies finish the peg task when the last corner lies close above the goal?

A grid of peg corner families (:func:`fabco_demonstrators.families.peg_corner`): the corner
1.5, 2.5 or 3.5 cm above the goal vial's rim, approached level from +x (the wall's side),
+y, -x or -y, taken as a stop (with a pause) or in one rounded motion. Per cell: 30 feasible
demonstrations with 0.3 mm motion-capture noise, labelled by the dynamics models (FPL
weights), the default trainer (``train.py policy``'s defaults), 10 rollouts on the robot
from the env's start noise. Printed and saved: success rate, the final tip's distance from
the goal's axis (mm), the failures.

``--recording cut`` trains on each demonstration cut at the first frame the task counts as
complete, the recording rule ``docs/decisions/0001`` replaced; ``whole`` (the default) on the
whole demonstration. ``--variant`` changes one part of the trainer at a time
(:data:`VARIANTS`: the corrective augmentation, the chunk length and with it the temporal
ensembling, the direction of travel, the ensembling order, the labels' source), to see what
each contributes to where the policy turns at the corner.

    python benchmarks/corner_families.py --env fabco/PegInsertion-v0 \\
        --models outputs/dynamics/peg --output results/corner_families_v0.json
    python benchmarks/corner_families.py --env fabco/PegInsertionArm-v0 \\
        --models outputs/dynamics/peg_arm --output results/corner_families_v1.json
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import fabco_envs  # noqa: F401  (registers the env ids)
from fabco_demonstrators.families import CORNERS, family, peg_corner
from fabco_dynamics.models import DynamicsModels
from fabco_envs.peg_insertion import LEFT_VIAL
from fabco_pipelines.provenance import provenance
from fabco_pipelines.recording import label_demonstration
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.training import train_policy

HEIGHTS = (0.015, 0.025, 0.035)
"""Corner heights above the goal's rim (m)."""
AZIMUTHS = (0, 90, 180, 270)
"""Approach directions (degrees about the goal's axis; 0 = from +x, the wall's side)."""
DEMOS, ROLLOUTS = 30, 10
DEMO_SEED = 0
ROLLOUT_SEED = 5000
"""First rollout seed (the env's start noise), as in ``benchmarks/labels.py``."""
RECORDINGS = ("whole", "cut")
VARIANTS: dict[str, dict] = {
    "default": {},
    "no-corrective": {"corrective_noise": None},
    "k1": {"k": 1},
    "pose-alone": {"history": 0},
    "oldest-first": {"newest_first": False},
    "idm-labels": {"labels": "idm"},
}
"""Trainer changes, one part at a time (``train_policy`` keyword arguments)."""


def cut_at_completion(env_id: str, poses: np.ndarray) -> np.ndarray:
    """The poses (T, 6) up to and including the first frame at which ``env_id``'s
    demonstration mode counts the task as complete (all of them if it never does)."""
    env = gym.make(env_id, mode="demonstration", max_episode_steps=None)
    env.reset(options={"initial_pose": poses[0]})
    try:
        for t in range(1, len(poses)):
            if env.step(poses[t])[-1]["is_success"]:
                return poses[: t + 1]
    finally:
        env.close()
    return poses


@functools.cache
def _models(path: str) -> DynamicsModels:
    torch.set_num_threads(1)
    return DynamicsModels.from_pretrained(path)


def run_cell(
    env_id: str, models_path: str, height: float, azimuth: int, corner: str, recording: str,
    variant: str = "default", demos: int = DEMOS, rollouts: int = ROLLOUTS,
) -> dict:  # fmt: skip
    """Train the default policy on one cell's demonstrations and roll it out."""
    models = _models(models_path)
    make = functools.partial(peg_corner, height=height, azimuth=np.radians(azimuth), corner=corner)
    poses = family(env_id, make, demos, DEMO_SEED)
    if recording == "cut":
        poses = [cut_at_completion(env_id, p) for p in poses]
    labels = [label_demonstration(models, p) for p in poses]
    episodes = [
        {"states": p, "actions": lab.actions, "weights": lab.weight}
        for p, lab in zip(poses, labels, strict=True)
    ]
    policy, _ = train_policy(
        episodes, progress=False, task=env_id, robot_limits=models.robot_limits.to_dict(),
        **VARIANTS[variant],
    )  # fmt: skip
    info = evaluate_policy(
        policy, env_id, rollouts, seed=ROLLOUT_SEED, reference_paths=[p[:, :3] for p in poses]
    )
    off = [float(np.linalg.norm(path[-1, :2] - LEFT_VIAL) * 1000) for path in info["paths"]]
    return {
        "height_m": height,
        "azimuth_deg": azimuth,
        "corner": corner,
        "recording": recording,
        "variant": variant,
        "successes": int(sum(e["success"] for e in info["per_episode"])),
        "rollouts": rollouts,
        "off_axis_mm_mean": float(np.mean(off)),
        "off_axis_mm_max": float(np.max(off)),
        "failures": [e["failure"] for e in info["per_episode"] if e["failure"]],
        "weight_one_share": float(np.mean(np.concatenate([lab.weight for lab in labels]) == 1)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True, choices=sorted(fabco_envs.task_ids()))
    parser.add_argument("--models", required=True, help="dynamics models of --env")
    parser.add_argument("--recording", choices=RECORDINGS, nargs="+", default=["whole"])
    parser.add_argument("--heights", type=float, nargs="+", default=list(HEIGHTS))
    parser.add_argument("--azimuths", type=int, nargs="+", default=list(AZIMUTHS))
    parser.add_argument("--corners", choices=CORNERS, nargs="+", default=list(CORNERS))
    parser.add_argument("--variant", choices=sorted(VARIANTS), nargs="+", default=["default"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--output", type=Path, required=True, help="JSON to write")
    args = parser.parse_args(argv)
    if "Peg" not in args.env:
        parser.error(f"--env {args.env}: the corner families are peg demonstrations")
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    axes = (args.heights, args.azimuths, args.corners, args.recording, args.variant)
    cells = list(itertools.product(*axes))
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=spawn) as pool:
        futures = [pool.submit(run_cell, args.env, args.models, *cell) for cell in cells]
        rows = []
        for future in futures:
            row = future.result()
            rows.append(row)
            print(
                f"{row['variant']:13s} {row['recording']:5s} "
                f"h {row['height_m'] * 100:.1f} cm  from {row['azimuth_deg']:3d} deg  "
                f"{row['corner']:5s}  "
                f"{row['successes']}/{row['rollouts']}  off-axis mean "
                f"{row['off_axis_mm_mean']:.1f} max {row['off_axis_mm_max']:.1f} mm  "
                f"{','.join(row['failures'])}",
                flush=True,
            )
    summary = {}
    for recording, variant in itertools.product(args.recording, args.variant):
        mine = [r for r in rows if (r["recording"], r["variant"]) == (recording, variant)]
        summary[f"{recording}/{variant}"] = {
            "success_rate": sum(r["successes"] for r in mine) / sum(r["rollouts"] for r in mine),
            "lowest_cell_success": min(r["successes"] / r["rollouts"] for r in mine),
            "off_axis_mm_max": max(r["off_axis_mm_max"] for r in mine),
        }
        print(f"{recording}/{variant}: {summary[f'{recording}/{variant}']}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(
        json.dumps(
            {"env": args.env, "models": args.models, "demos": DEMOS, "summary": summary,
             "cells": rows, "provenance": provenance()},
            indent=1,
        ) + "\n"
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
