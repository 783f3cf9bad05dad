"""Action labels you can trust: label drift, label ablation and unseen demonstration families.

Demonstrations come from ``fabco_demonstrators.families`` (feasible shapes the scripted
demonstrator does not make, with 0.3 mm motion-capture noise). The true label of a frame is
the twist that makes the robot reproduce the noise-free demonstration: the lag-inverted
finite-difference twist (:func:`fabco_feasibility.robot_prior.lag_inverted_twist`, time
constant = command lag + servo); replayed open loop on the robot env it reproduces the
demonstration (``docs/labels.md`` gives how closely).

    # IDM variants on one robot-data recording (train.py dynamics writes OUT/robot_data);
    # they go to OUTPUT_DIR/models/NAME
    python benchmarks/labels.py variants --robot-data outputs/dynamics/peg/robot_data --epochs 40
    # label drift and error of each model on held-out feasible motion
    python benchmarks/labels.py drift --models outputs/labels/models/*
    # the same policy trained on the same demonstrations with different labels
    python benchmarks/labels.py ablation \\
        --models fixed=outputs/labels/models/motion3-executed-noise \\
        paper=outputs/labels/models/paper delta=outputs/labels/models/delta-commanded
    # per-family success (both tasks) with the default labels, FPL and the default trainer
    # (the pose alone); add --history 3 --label-lead 0.06 for the direction-of-travel option
    python benchmarks/labels.py families --peg-models DIR --circle-models DIR
    # what the corrective augmentation and the normalisation floor buy
    python benchmarks/labels.py families --peg-models DIR --variant no-corrective

The figures and the exact commands behind them are in ``docs/labels.md``.
Everything prints a table and writes JSON beside it under ``--output-dir``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from fabco_datasets.episodes import read_sidecar
from fabco_demonstrators.families import FAMILIES, clean_family, family
from fabco_demonstrators.scripted import scripted_demonstrations
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import train_dynamics
from fabco_envs.tasks import task_spec
from fabco_feasibility.robot_prior import (
    lag_inverted_twist,
    lag_lead,
    response_time_constant,
    smooth_positions,
)
from fabco_pipelines.recording import label_demonstration
from fabco_pipelines.workflows import robot_episodes
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.training import (
    LABEL_SOURCES,
    PolicyTrainingConfig,
    train_policy,
)

PEG, CIRCLE = "fabco/PegInsertion-v0", "fabco/CircleTracing-v0"
LABEL_SEED = 100
"""Seed of the held-out demonstrations the label figures are measured on."""
TRAIN_SEED = 0
"""Seed of the demonstrations policies are trained on."""
SANITY_DEMOS = {PEG: 30, CIRCLE: 8}
SANITY_ROLLOUTS = {PEG: 10, CIRCLE: 5}
SANITY_ROLLOUT_SEED = 1000
"""The sanity check's demonstrations, rollouts and first rollout seed
(``benchmarks/fpl_ablation.py --sanity``)."""
ROLLOUT_SEED = 5000
"""First rollout seed (the env's start noise); training never uses seeds from here on."""
VARIANTS = {
    "paper": {"idm_input": "paper", "idm_target": "commanded", "pose_noise": 0.0},
    "delta-commanded": {"idm_input": "delta", "idm_target": "commanded", "pose_noise": 0.0},
    "delta-executed": {"idm_input": "delta", "idm_target": "executed", "pose_noise": 0.0},
    "motion1-executed": {
        "idm_input": "motion", "idm_past": 1, "idm_target": "executed", "pose_noise": 0.0
    },
    "motion3-executed": {
        "idm_input": "motion", "idm_past": 3, "idm_target": "executed", "pose_noise": 0.0
    },
    "motion3-executed-noise": {
        "idm_input": "motion", "idm_past": 3, "idm_target": "executed", "pose_noise": 0.0003
    },
}  # fmt: skip
"""IDM parametrisations compared on the same robot data (``delta-commanded``: the ``"delta"``
input with the commanded target; ``paper``: the paper's IDM input and target)."""
TRAINER_VARIANTS = {
    "default": {},
    "no-corrective": {"corrective_noise": None},
    "no-floor": {"normalization_floor": False},
}
"""Policy trainers compared per family: the default, without the corrective augmentation,
without the physical normalisation floor."""


def true_labels(clean: np.ndarray, limits, dt: float) -> np.ndarray:
    """The twists (T, 6) that reproduce a noise-free demonstration on the robot."""
    return lag_inverted_twist(clean, dt, response_time_constant(limits))


def smoothed_lag_inverse(poses: np.ndarray, limits, dt: float) -> np.ndarray:
    """Label source (b): the lag-inverted twist of the positions smoothed by a
    Savitzky-Golay filter (:func:`fabco_feasibility.robot_prior.smooth_positions`), no learned
    model."""
    return true_labels(smooth_positions(poses), limits, dt)


def label_figures(labeller, env_id: str, families: list[str], n: int, limits, dt) -> dict:
    """Drift on held-still axes and per-frame error (mm/s) of ``labeller(poses) -> (T, 6)``."""
    speed = limits.max_linear_speed
    still, errors, per_axis = [], [], []
    for name in families:
        for noisy, clean in zip(
            family(env_id, name, n, LABEL_SEED),
            clean_family(env_id, name, n, LABEL_SEED),
            strict=True,
        ):
            label, truth = labeller(noisy)[:, :3], true_labels(clean, limits, dt)[:, :3]
            moving = np.linalg.norm(truth, axis=1) > 0.02
            for axis in range(3):
                held = moving & (np.abs(truth[:, axis]) < 0.001)
                per_axis.append((axis, label[held, axis]))
            if env_id == PEG and name == "lift-cross-descend":
                still.append(label[moving & (np.abs(truth[:, 0]) < 0.001), 0])
            errors.append(np.abs(label - truth)[moving])
    errors = np.vstack(errors)
    held = {"xyz"[a]: np.concatenate([v for b, v in per_axis if b == a]) * 1000 for a in range(3)}
    out = {
        "per_frame_error_mm_s": float(errors.mean() * 1000),
        "per_frame_error_pct_limit": float(100 * errors.mean() / speed),
        "per_frame_error_p95_mm_s": float(np.quantile(errors, 0.95) * 1000),
        "held_still_mean_mm_s": {k: float(v.mean()) for k, v in held.items() if v.size},
        "held_still_frames": {k: int(v.size) for k, v in held.items()},
    }
    if still:
        x = np.concatenate(still) * 1000
        out["lcd_x_drift_mm_s"] = [float(x.mean()), float(x.std()), int(x.size)]
    return out


def _idm_labeller(models: DynamicsModels):
    return lambda poses: models.feasibility(poses).actions


def _models(path: str) -> DynamicsModels:
    return DynamicsModels.from_pretrained(path).eval()


def cmd_variants(args: argparse.Namespace) -> None:
    episodes = robot_episodes(Path(args.robot_data))
    task = read_sidecar(args.robot_data)["task"]
    for name in args.only or list(VARIANTS):
        out = args.output_dir / name
        if (out / "config.json").is_file():
            continue
        start = time.perf_counter()
        result = train_dynamics(
            episodes, task, epochs=args.epochs, seed=0, progress=False, **VARIANTS[name]
        )
        result.models.save_pretrained(out)
        print(f"{name}: trained in {time.perf_counter() - start:.0f} s", flush=True)


def cmd_drift(args: argparse.Namespace) -> None:
    rows = {}
    first = _models(args.models[0])
    limits, dt = first.robot_limits, first.dt
    sources = {Path(p).name: _models(p) for p in args.models}
    labellers = {name: _idm_labeller(m) for name, m in sources.items()}
    labellers["lag-inverse(noisy)"] = lambda p: true_labels(p, limits, dt)
    labellers["lag-inverse(smoothed)"] = lambda p: smoothed_lag_inverse(p, limits, dt)
    env_id = first.task
    for name, labeller in labellers.items():
        rows[name] = label_figures(labeller, env_id, list(FAMILIES[env_id]), args.demos, limits, dt)
        r = rows[name]
        drift = r.get("lcd_x_drift_mm_s", [np.nan, np.nan, 0])
        print(
            f"{name:24s} LCD x drift {drift[0]:6.2f} ± {drift[1]:5.2f} mm/s ({drift[2]} frames)"
            f"  held-still means x/y/z "
            + "/".join(f"{r['held_still_mean_mm_s'].get(k, np.nan):5.2f}" for k in "xyz")
            + f"  per-frame error {r['per_frame_error_mm_s']:5.1f} mm/s"
            f" ({r['per_frame_error_pct_limit']:4.1f} % of limit, p95"
            f" {r['per_frame_error_p95_mm_s']:5.1f})",
            flush=True,
        )
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / f"drift_{env_id.split('/')[1]}.json").write_text(json.dumps(rows, indent=2))


def _off_axis_mm(path: np.ndarray) -> float:
    """Lateral distance (mm) of the rollout's final tip position from the goal vial's axis."""
    from fabco_envs.peg_insertion import LEFT_VIAL

    return float(np.linalg.norm(path[-1, :2] - LEFT_VIAL) * 1000)


def train_and_evaluate(
    env_id: str, demos: list[np.ndarray], actions: list[np.ndarray], weights, rollouts: int,
    limits, epochs: int | None, seed: int = 0, rollout_seed: int = ROLLOUT_SEED,
    **train: object,
) -> dict:  # fmt: skip
    episodes = [
        {"states": d, "actions": a, **({"weights": w} if w is not None else {})}
        for d, a, w in zip(demos, actions, weights, strict=True)
    ]
    kwargs = {} if epochs is None else {"epochs": epochs}
    policy, history = train_policy(
        episodes, fpl=weights[0] is not None, seed=seed, progress=False, task=env_id,
        robot_limits=limits.to_dict(), **kwargs, **train,
    )  # fmt: skip
    info = evaluate_policy(
        policy, env_id, rollouts, seed=rollout_seed, reference_paths=[d[:, :3] for d in demos]
    )
    agg = info["aggregated"]
    row = {
        "pc_success": agg["pc_success"],
        "successes": sum(e["success"] for e in info["per_episode"]),
        "rollouts": rollouts,
        "failures": agg["failures"],
        "mean_hausdorff_mm": 1000 * agg["mean_hausdorff"],
        "train_time_s": history["train_time_s"],
    }
    if env_id == PEG:
        row["off_axis_mm"] = [_off_axis_mm(p) for p in info["paths"]]
    else:
        row["max_radius_mm"] = [
            float(np.linalg.norm(p[:, :2], axis=1).max() * 1000) for p in info["paths"]
        ]
    return row


def cmd_ablation(args: argparse.Namespace) -> None:
    named = dict(item.split("=", 1) for item in args.models)
    models = {name: _models(path) for name, path in named.items()}
    any_models = next(iter(models.values()))
    limits, dt, env_id = any_models.robot_limits, any_models.dt, any_models.task
    demos = family(env_id, args.family, args.demos, TRAIN_SEED)
    clean = clean_family(env_id, args.family, args.demos, TRAIN_SEED)
    sources = {
        f"IDM {name}": [m.feasibility(d).actions for d in demos] for name, m in models.items()
    }
    if not args.models_only:
        sources["lag-inverse(smoothed)"] = [smoothed_lag_inverse(d, limits, dt) for d in demos]
        sources["true twist (oracle)"] = [true_labels(c, limits, dt) for c in clean]
    rows = {}
    for name, actions in sources.items():
        # The labels as they are, on the pose-only policy (as measured in docs/labels.md).
        row = train_and_evaluate(
            env_id, demos, actions, [None] * len(demos), args.rollouts, limits, args.epochs,
            history=0, label_lead=0.0, labels="idm",
        )  # fmt: skip
        rows[name] = row
        off = row.get("off_axis_mm")
        print(
            f"{name:28s} success {row['successes']}/{row['rollouts']}"
            + (
                f"  off-axis at the vial {np.mean(off):5.1f} mm (max {np.max(off):5.1f})"
                if off
                else ""
            )
            + f"  Hausdorff {row['mean_hausdorff_mm']:6.1f} mm  failures {row['failures']}",
            flush=True,
        )
    args.output_dir.mkdir(parents=True, exist_ok=True)
    tag = "_".join(named) + ("" if args.models_only else "_reference")
    out = args.output_dir / f"ablation_{env_id.split('/')[1]}_{args.family}_{tag}.json"
    out.write_text(json.dumps(rows, indent=2))


def _scripted(env_id: str, n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The sanity check's scripted demonstrations 0..n-1 (seed 0) and their noise-free twins."""
    spec = task_spec(env_id)
    clean = [spec.scripted_poses(np.random.default_rng((0, i)), spec.fps) for i in range(n)]
    return scripted_demonstrations(spec, n, 0, spec.fps), clean


def _frames_late(labels: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Mean |label - truth| (m/s) over the moving frames, and the summed
    ``|label_t - truth_{t-s}|`` for each shift s of -2 ... 2 frames by 0.1 (the minimum at
    s > 0: the labels trail the truth by s frames)."""
    t = np.arange(len(truth))
    moving = np.linalg.norm(truth[:, :3], axis=1) > 0.02
    moving[:3] = moving[-3:] = False
    costs = []
    for s in np.linspace(-2.0, 2.0, 41):
        shifted = np.column_stack([np.interp(t - s, t, truth[:, i]) for i in range(3)])
        costs.append(np.abs(labels[:, :3] - shifted)[moving].sum())
    return np.abs(labels[:, :3] - truth[:, :3])[moving].mean(), costs


def cmd_lag(args: argparse.Namespace) -> None:
    rows = {}
    shifts = np.linspace(-2.0, 2.0, 41)
    for env_id, path in ((PEG, args.peg_models), (CIRCLE, args.circle_models)):
        models = _models(path)
        limits, dt = models.robot_limits, models.dt
        lead = response_time_constant(limits)
        sources = {"scripted": _scripted(env_id, SANITY_DEMOS[env_id])}
        for name in FAMILIES[env_id]:
            sources[name] = (
                family(env_id, name, args.demos, LABEL_SEED),
                clean_family(env_id, name, args.demos, LABEL_SEED),
            )
        for name, (demos, clean) in sources.items():
            for led in (False, True):
                errors, costs = [], np.zeros(len(shifts))
                for noisy, c in zip(demos, clean, strict=True):
                    labels = models.feasibility(noisy).actions
                    if led:
                        labels = lag_lead(labels, dt, lead)
                    error, cost = _frames_late(labels, true_labels(c, limits, dt))
                    errors.append(error)
                    costs += cost
                key = f"{env_id} {name}" + (" led" if led else "")
                rows[key] = {
                    "per_frame_error_mm_s": float(1000 * np.mean(errors)),
                    "frames_late": float(shifts[np.argmin(costs)]),
                }
                print(
                    f"{env_id:24s} {name:20s} IDM labels{' led by the lag' if led else '':15s}"
                    f" per-frame error {rows[key]['per_frame_error_mm_s']:5.1f} mm/s,"
                    f" {rows[key]['frames_late']:+.1f} frames late",
                    flush=True,
                )
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / "lag.json").write_text(json.dumps(rows, indent=2))


def cmd_scripted(args: argparse.Namespace) -> None:
    rows = {}
    for env_id, path in ((PEG, args.peg_models), (CIRCLE, args.circle_models)):
        if path is None:
            continue
        models = _models(path)
        limits, dt = models.robot_limits, models.dt
        demos, clean = _scripted(env_id, SANITY_DEMOS[env_id])
        labels = [label_demonstration(models, d) for d in demos]
        sources = {
            "IDM": ([lab.actions for lab in labels], [lab.weight for lab in labels], 0.0),
            "IDM led by the lag": (
                [lab.actions for lab in labels],
                [lab.weight for lab in labels],
                None,
            ),
            "true twist": ([true_labels(c, limits, dt) for c in clean], [None] * len(demos), 0.0),
        }
        for name in args.labels:
            actions, weights, lead = sources[name]
            row = train_and_evaluate(
                env_id, demos, actions, weights, SANITY_ROLLOUTS[env_id], limits, args.epochs,
                rollout_seed=SANITY_ROLLOUT_SEED, history=args.history, label_lead=lead,
                labels="idm",
            )  # fmt: skip
            rows[f"{env_id} {name}"] = row
            off, radius = row.get("off_axis_mm"), row.get("max_radius_mm")
            print(
                f"{env_id:24s} {name:20s} history {args.history}:"
                f" success {row['successes']}/{row['rollouts']}"
                + (f"  off-axis {np.mean(off):4.2f} mm" if off else "")
                + (f"  max radius {np.mean(radius):5.1f} mm" if radius else "")
                + f"  Hausdorff {row['mean_hausdorff_mm']:6.1f} mm  failures {row['failures']}",
                flush=True,
            )
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / f"scripted_history{args.history}.json").write_text(
        json.dumps(rows, indent=2)
    )


def cmd_families(args: argparse.Namespace) -> None:
    rows = {}
    for env_id, path in ((PEG, args.peg_models), (CIRCLE, args.circle_models)):
        if path is None:
            continue
        models = _models(path)
        for name in FAMILIES[env_id]:
            if args.families and name not in args.families:
                continue
            demos = family(env_id, name, args.demos[env_id == CIRCLE], args.demo_seed)
            labels = [label_demonstration(models, d) for d in demos]
            row = train_and_evaluate(
                env_id, demos, [lab.actions for lab in labels], [lab.weight for lab in labels],
                args.rollouts, models.robot_limits, args.epochs, seed=args.seed,
                history=args.history, label_lead=args.label_lead, labels=args.labels,
                **TRAINER_VARIANTS[args.variant],
            )  # fmt: skip
            rows[f"{env_id} {name}"] = row
            off = row.get("off_axis_mm")
            print(
                f"{env_id:24s} {name:20s} success {row['successes']}/{row['rollouts']}"
                + (f"  off-axis {np.mean(off):4.1f} mm" if off else "")
                + f"  Hausdorff {row['mean_hausdorff_mm']:6.1f} mm  failures {row['failures']}",
                flush=True,
            )
    args.output_dir.mkdir(parents=True, exist_ok=True)
    same_lead = args.label_lead == PolicyTrainingConfig.label_lead
    name = "families" + (
        "" if args.history == PolicyTrainingConfig.history else f"_history{args.history}"
    ) + ("" if same_lead else f"_lead{args.label_lead:g}") + (
        "" if args.demo_seed == TRAIN_SEED else f"_demoseed{args.demo_seed}"
    ) + ("" if args.seed == 0 else f"_seed{args.seed}") + (
        "" if args.labels == PolicyTrainingConfig.labels else f"_{args.labels}"
    ) + (
        "" if args.variant == "default" else f"_{args.variant}"
    ) + ".json"  # fmt: skip
    (args.output_dir / name).write_text(json.dumps(rows, indent=2))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", type=Path, default=Path("outputs/labels"))
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("variants", help="train the IDM variants on one robot-data recording")
    p.add_argument("--robot-data", required=True)
    p.add_argument("--epochs", type=int, default=40)
    p.add_argument("--only", nargs="+", choices=list(VARIANTS))
    p = sub.add_parser("drift", help="label drift and error of models on held-out motion")
    p.add_argument("--models", nargs="+", required=True)
    p.add_argument("--demos", type=int, default=10, help="per family")
    p = sub.add_parser("ablation", help="one policy, one demo set, several label sources")
    p.add_argument("--models", nargs="+", required=True, metavar="NAME=DIR")
    p.add_argument("--family", default="lift-cross-descend")
    p.add_argument("--models-only", action="store_true", help="skip the model-free label sources")
    p.add_argument("--demos", type=int, default=20)
    p.add_argument("--rollouts", type=int, default=10)
    p.add_argument("--epochs", type=int)
    p = sub.add_parser("lag", help="how late the IDM labels are, with and without the lead")
    p.add_argument("--peg-models", required=True)
    p.add_argument("--circle-models", required=True)
    p.add_argument("--demos", type=int, default=10, help="per family")
    p = sub.add_parser(
        "scripted", help="the sanity check's scripted demonstrations, labelled several ways"
    )
    p.add_argument("--peg-models")
    p.add_argument("--circle-models")
    p.add_argument("--labels", nargs="+", default=["IDM", "IDM led by the lag", "true twist"])
    p.add_argument("--history", type=int, default=PolicyTrainingConfig.history)
    p.add_argument("--epochs", type=int)
    p = sub.add_parser("families", help="per-family success with one set of models per task")
    p.add_argument("--peg-models")
    p.add_argument("--circle-models")
    p.add_argument("--demos", nargs=2, type=int, default=[20, 8], metavar=("PEG", "CIRCLE"))
    p.add_argument("--rollouts", type=int, default=10)
    p.add_argument("--epochs", type=int)
    p.add_argument("--families", nargs="+", help="only these families")
    p.add_argument("--variant", choices=list(TRAINER_VARIANTS), default="default")
    p.add_argument(
        "--history", type=int, default=PolicyTrainingConfig.history,
        help="the policy's direction-of-travel window (0: the pose alone)",
    )  # fmt: skip
    p.add_argument(
        "--label-lead", type=float, default=PolicyTrainingConfig.label_lead,
        help="lag (s) inverted on the IDM labels (default 0: as they are; 0.06: the robot's lag)",
    )  # fmt: skip
    p.add_argument(
        "--demo-seed", type=int, default=TRAIN_SEED, help="seed of the training demonstrations"
    )
    p.add_argument("--seed", type=int, default=0, help="seeds the policy's training")
    p.add_argument(
        "--labels", choices=LABEL_SOURCES, default=PolicyTrainingConfig.labels,
        help="what the policy learns: the IDM's labels or the demonstrations' commands",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.command == "variants":
        args.output_dir = (
            args.output_dir / "models" if args.output_dir.name != "models" else args.output_dir
        )
    torch.set_num_threads(1)
    {
        "variants": cmd_variants,
        "drift": cmd_drift,
        "ablation": cmd_ablation,
        "families": cmd_families,
        "lag": cmd_lag,
        "scripted": cmd_scripted,
    }[args.command](args)


if __name__ == "__main__":
    main()
