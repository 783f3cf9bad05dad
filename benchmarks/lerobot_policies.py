"""FABCO's learning inside LeRobot, measured: the plugin policy against ``train.py policy``,
and LeRobot's ACT with and without FPL, on one dataset recorded by simulated subjects.

The dataset is the FPL ablation's contaminated peg mix (``benchmarks/fpl_ablation.py``):
``--scripted`` feasible scripted demonstrations plus simulated subjects 1 and 2 demonstrating
without feedback (``--per-subject`` each), labelled by the dynamics models of
``--dynamics-dir`` (trained here with ``train.py dynamics``'s defaults when missing). On it:

- ``train.py policy``: :func:`fabco_policies.training.train_policy` with FPL,
- ``lerobot-train --policy.type=fabco_chunking`` (the plugin, FPL),
- ``lerobot-train --policy.type=act_fpl`` (ACT, L1 weighted by FPL),
- ``lerobot-train --policy.type=act`` (LeRobot's ACT as it is).

What they learn (``--labels``): ``idm``, the dataset's ``action`` column (the IDM's labels)
on the pose alone, for all four (``train.py policy --history 0 --labels idm``); ``training``,
what ``train.py policy`` learns by default: it trains on the recording with its defaults
(the direction of travel, the commands retimed to the robot's speed), and the three
``lerobot-train`` runs train on ``fabco-dataset training-labels`` of the recording (the
plugin with its default direction of travel; ACT sees the pose and the target).

All four take the same number of optimiser steps at the same batch size (``--steps``,
``--batch-size``; ``train.py policy``'s epochs are set to match). Every checkpoint is rolled
out by :func:`fabco_policies.evaluation.evaluate_policy` (``--rollouts`` episodes, seeds
1000+, the robot's limits), which also measures the Hausdorff distance to all the
demonstrations; the ``fabco_chunking`` checkpoint is loaded as ``eval.py`` loads it, the ACTs
through their own LeRobot processors (:class:`fabco_policies.lerobot_plugin.rollout.LeRobotRunner`).
Printed: one row per policy (success %, mean Hausdorff mm, failures, training time).

    python benchmarks/lerobot_policies.py [--labels idm|training] [--output results/X.json]

A small budget, sized for a shared CPU: LeRobot's data loader reads each sample's 8-step action
chunk from the dataset, which dominates training time here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch
from fpl_ablation import _record

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_pipelines.provenance import write_results
from fabco_pipelines.training_labels import write_training_labels
from fabco_pipelines.workflows import policy_episodes, reference_paths, train_dynamics_models
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.lerobot_plugin.conversion import load_lerobot_chunking_policy
from fabco_policies.lerobot_plugin.rollout import LeRobotRunner
from fabco_policies.training import make_chunks, train_policy

ENV_ID = "fabco/PegInsertion-v0"
PLUGIN = "fabco_policies.lerobot_plugin"
ACT_FLAGS = [
    "--policy.chunk_size=8",
    "--policy.n_action_steps=8",
    "--policy.dim_model=256",
    "--policy.dim_feedforward=1024",
    "--policy.n_encoder_layers=2",
    "--policy.n_vae_encoder_layers=2",
]
"""A smaller ACT than LeRobot's default (512 wide, 3200 feed-forward, 4 + 4 layers) for the CPU;
chunks of 8 as FABCO's, executed open-loop as LeRobot's ACT does by default."""


ACT_LR = ["--policy.optimizer_lr=1e-4"]
"""ACT's learning rate here (LeRobot's default 1e-5 barely moves in a few hundred steps)."""


def lerobot_train(
    policy_args: list[str], root: Path, repo_id: str, out: Path, steps: int, batch: int, seed: int
) -> tuple[Path, float]:
    """Run ``lerobot-train`` (offline, CPU); returns the last checkpoint and the wall time (s)."""
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    timing = out.parent / f"{out.name}.train_s.json"
    if checkpoint.is_dir() and timing.is_file():
        return checkpoint, json.loads(timing.read_text())["train_s"]
    cmd = [
        str(Path(sys.executable).parent / "lerobot-train"),
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        *policy_args,
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        f"--steps={steps}",
        f"--batch_size={batch}",
        f"--save_freq={steps}",
        f"--log_freq={max(1, steps // 10)}",
        "--num_workers=1",
        f"--seed={seed}",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    start = time.perf_counter()
    result = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - start
    (out.parent / f"{out.name}.log").write_text(result.stdout + result.stderr)
    if result.returncode != 0:
        raise RuntimeError(f"lerobot-train failed:\n{result.stderr[-3000:]}")
    timing.write_text(json.dumps({"train_s": wall}))
    return checkpoint, wall


def main(argv: list[str] | None = None) -> None:
    """Record the dataset, train the four policies, roll them out, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dynamics-dir", type=Path, default=Path("outputs/dynamics/peg"))
    parser.add_argument("--output-dir", type=Path, default=Path("outputs/lerobot_policies"))
    parser.add_argument("--scripted", type=int, default=20, help="feasible demonstrations")
    parser.add_argument("--per-subject", type=int, default=10, help="per simulated subject")
    parser.add_argument("--steps", type=int, default=500, help="optimiser steps of each policy")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--rollouts", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--parallel", action="store_true", help="run the three lerobot-train jobs at once"
    )
    parser.add_argument("--labels", choices=("idm", "training"), default="idm")
    parser.add_argument("--output", type=Path, help="also write the rows here (results JSON)")
    args = parser.parse_args(argv)
    torch.set_num_threads(2)
    start = time.perf_counter()
    out = args.output_dir.resolve()
    out.mkdir(parents=True, exist_ok=True)

    dynamics = args.dynamics_dir
    if not (dynamics / "config.json").is_file():
        print(f"training dynamics models into {dynamics}", flush=True)
        train_dynamics_models(ENV_ID, dynamics, progress=False)
    repo_id = f"local/peg_mixed_{args.scripted}_{args.per_subject}"
    root = out / repo_id.split("/")[1]
    _record(ENV_ID, root, dynamics, args.scripted, (1, 2), args.per_subject)
    sidecar = read_sidecar(root)
    data = policy_episodes(root)
    train_root, train_repo = root, repo_id
    if args.labels == "training":
        train_root = out / f"{root.name}_labels"
        train_repo = f"{repo_id}_labels"
        if not train_root.exists():
            write_training_labels(root, train_root, repo_id=train_repo)
    learnt = [
        {"states": e["observation.state"], "actions": e["action"], "weights": e["weight"]}
        for e in load_episodes(train_root, required=("action", "weight"))
    ]
    references = reference_paths(root, ENV_ID)
    n_frames = sum(len(e["states"]) for e in data)
    weight_one = float(np.mean(np.concatenate([e["weights"] for e in data]) > 0))
    print(f"dataset {root}: {len(data)} episodes, {n_frames} frames, weight 1 on {weight_one:.0%}")

    rows = []

    def evaluate(name: str, policy, train_s: float) -> None:
        info = evaluate_policy(
            policy, ENV_ID, args.rollouts, seed=1000, reference_paths=references,
            output_dir=out / f"eval_{name.split()[1 if name.startswith('lerobot') else 0]}_"
            f"{args.labels}",
        )  # fmt: skip
        agg = info["aggregated"]
        row = {
            "policy": name,
            "pc_success": agg["pc_success"],
            "mean_hausdorff_mm": None
            if agg["mean_hausdorff"] is None
            else 1000 * agg["mean_hausdorff"],
            "failures": {k: v for k, v in agg["failures"].items() if v},
            "train_s": train_s,
        }
        rows.append(row)
        print(json.dumps(row), flush=True)

    # train.py policy, with its epochs set to take args.steps optimiser steps on the frames
    # it learns (the retimed ones with its default labels).
    n_samples = sum(
        int((make_chunks(e["states"], e["actions"], e["weights"], 8)[2].sum(1) > 0).sum())
        for e in learnt
    )
    epochs = max(1, round(args.steps / math.ceil(n_samples / args.batch_size)))
    labels = {"history": 0, "label_lead": 0.0, "labels": "idm"} if args.labels == "idm" else {}
    t0 = time.perf_counter()
    policy, history = train_policy(
        data, fpl=True, epochs=epochs, batch_size=args.batch_size, seed=args.seed,
        progress=False, task=sidecar.get("task"), fps=float(sidecar.get("fps", 20.0)),
        robot_limits=sidecar.get("robot_limits"), **labels,
    )  # fmt: skip
    train_s = time.perf_counter() - t0
    steps = epochs * math.ceil(n_samples / args.batch_size)
    print(f"train.py policy: {epochs} epochs = {steps} steps in {train_s:.0f} s", flush=True)
    evaluate("train.py policy (FPL)", policy, train_s)

    plugin_history = ["--policy.history=0"] if args.labels == "idm" else []
    runs = {
        "lerobot-train fabco_chunking (FPL)": ["--policy.type=fabco_chunking", *plugin_history],
        "lerobot-train act_fpl (FPL)": ["--policy.type=act_fpl", *ACT_FLAGS],
        "lerobot-train act (no FPL)": ["--policy.type=act", *ACT_FLAGS],
    }
    pool = ThreadPoolExecutor(len(runs) if args.parallel else 1)
    jobs = {
        name: pool.submit(
            lerobot_train,
            [
                *policy_args,
                *(ACT_LR if "act" in name else []),
                f"--policy.discover_packages_path={PLUGIN}",
            ],
            train_root,
            train_repo,
            out / f"{name.split()[1]}_{args.labels}",
            args.steps,
            args.batch_size,
            args.seed,
        )  # fmt: skip
        for name, policy_args in runs.items()
    }
    for name, job in jobs.items():
        checkpoint, train_s = job.result()
        print(f"{name}: {args.steps} steps in {train_s:.0f} s", flush=True)
        if "fabco_chunking" in name:
            runner = load_lerobot_chunking_policy(checkpoint, expected_task=ENV_ID)
        else:
            runner = LeRobotRunner(checkpoint, ENV_ID, robot_limits=sidecar.get("robot_limits"))
        evaluate(name, runner, train_s)

    print(
        f"\npeg mix {args.scripted} scripted + 2 x {args.per_subject} simulated (no feedback), "
        f"{len(data)} episodes, {n_frames} frames; {args.steps} steps x batch {args.batch_size}, "
        f"seed {args.seed}; {args.rollouts} rollouts (seeds 1000+)\n"
    )
    print("| policy | success | mean Hausdorff | failures | training |")
    print("|---|---|---|---|---|")
    for r in rows:
        n_ok = round(r["pc_success"] * args.rollouts / 100)
        haus = "-" if r["mean_hausdorff_mm"] is None else f"{r['mean_hausdorff_mm']:.0f} mm"
        fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "-"
        success = f"{r['pc_success']:.0f} % ({n_ok}/{args.rollouts})"
        print(f"| {r['policy']} | {success} | {haus} | {fails} | {r['train_s']:.0f} s |")
    summary = {"args": {k: str(v) for k, v in vars(args).items()}, "rows": rows}
    summary["dataset"] = {"episodes": len(data), "frames": n_frames, "learnt_frames": sum(
        len(e["states"]) for e in learnt), "weight_one_share": weight_one}  # fmt: skip
    summary["wall_s"] = time.perf_counter() - start
    (out / f"summary_{args.labels}.json").write_text(json.dumps(summary, indent=2))
    if args.output:
        write_results(args.output, summary, "benchmarks/lerobot_policies.py")
    print(f"\nwall time {summary['wall_s']:.0f} s; results in {out}")


if __name__ == "__main__":
    main()
