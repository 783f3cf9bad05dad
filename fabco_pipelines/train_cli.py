"""Train FABCO models from the command line.

    python train.py dynamics --env fabco/PegInsertion-v0 --output-dir outputs/dynamics/peg
    python train.py policy --dataset-root outputs/demos/peg --output-dir outputs/policy/peg

Everything here is a thin layer over :mod:`fabco_pipelines.workflows`; the tuning flags and
their defaults come from :class:`fabco_envs.robot_episodes.RobotDataConfig`,
:class:`fabco_dynamics.training.DynamicsTrainingConfig` and
:class:`fabco_policies.training.PolicyTrainingConfig`. Exit status 0 / 1 (a failure,
one line on stderr) / 2 (a usage error), as every FABCO CLI
(:func:`fabco_pipelines.cli_support.run_cli`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import fabco_envs
from fabco_datasets.schema import POSE_NAMES, TWIST_NAMES
from fabco_dynamics.training import DynamicsTrainingConfig
from fabco_envs.robot_episodes import RobotDataConfig
from fabco_hub.datasets import pull_dataset
from fabco_pipelines.cli_support import add_config_arguments, run_cli
from fabco_pipelines.plain_robot_data import DEFAULT_POSE_KEY, DEFAULT_TWIST_KEY
from fabco_pipelines.workflows import (
    EpisodeSelection,
    train_dynamics_models,
    train_policy_from_dataset,
)
from fabco_policies.training import PolicyTrainingConfig


def _dynamics(args: argparse.Namespace) -> None:
    run = train_dynamics_models(
        args.env,
        args.output_dir,
        episodes=args.episodes,
        seed=args.seed,
        dataset_root=args.dataset_root,
        epochs=args.epochs,
        paper_idm=args.paper_idm,
        pose_key=args.pose_key,
        joint_positions=args.joint_positions,
        twist_key=args.twist_key,
    )
    report = run.report
    errors = report["errors"]
    print(f"dynamics models for {report['task']} -> {run.output_dir}")
    print(
        f"  robot data: {report['robot_data']} ({report['train_transitions']} training transitions,"
        f" {report['episodes']['test']} held-out episodes)"
    )
    print("  IDM action MAE  " + _row(errors["idm_action_mae"], "mm/s | mrad/s"))
    print("  FDM next pose   " + _row(errors["fdm_next_pose_mae"], "mm | mrad"))
    for key in ("estimator", "paper_estimator"):
        figures = report[key]["figures"]
        print(f"  {report[key]['name']} estimator (aggregation {report[key]['aggregation']}):")
        for name in ("feasible", "overspeed_2x", "excursion_50mm"):
            f = figures[name]
            print(
                f"    {name:15s} median f_t {f['median_f']:.3f}"
                f"  weight 1 {f['weight_one_share']:6.1%}"
                f"  vibration {f['vibration_share']:6.1%}  ({f['steps']} steps)"
            )
        print(f"    AUROC {figures['auroc']:.3f}")
    for estimator, figures in report.get("arm_sets", {}).items():
        print(f"  {estimator} estimator on the arm's held-out sets:")
        for name, f in figures.items():
            if not isinstance(f, dict) or not f.get("steps"):
                continue
            auroc = f"  AUROC {f['auroc']:.3f}" if "auroc" in f else ""
            print(
                f"    {name:24s} median f_t {f['median_f']:.3f}"
                f"  weight 0 {1 - f['weight_one_share']:6.1%}"
                f"  vibration {f['vibration_share']:6.1%}{auroc}  ({f['steps']} steps)"
            )
    timing = report["timing_s"]
    print(f"  time: robot data {timing['robot_data']:.0f} s, training {timing['training']:.0f} s")
    print(f"  report: {run.output_dir / 'report.json'}")


def _policy(args: argparse.Namespace) -> None:
    root = args.dataset_root
    if args.repo_id is not None and not (root / "meta" / "info.json").is_file():
        print(f"pulling {args.repo_id} into {root}")
        pull_dataset(args.repo_id, root)
    run = train_policy_from_dataset(
        root,
        args.output_dir,
        fpl=args.fpl,
        episodes=args.episodes,
        seed=args.seed,
        epochs=args.epochs,
        history=args.history,
        label_lead=args.label_lead,
        labels=args.labels,
    )
    r = run.report
    print(f"policy for {r['task']} -> {run.output_dir}")
    print(
        f"  data: {root}, {len(r['episode_indices'])} episodes ({r['episodes']}), {r['steps']}"
        f" steps, mean f_t {r['mean_feasibility']:.3f}"
    )
    if r["fpl"]:
        print(
            f"  FPL: weight 1 on {r['weight_one_share']:.1%} of the steps,"
            f" {r['rejected_episodes']} episodes rejected"
        )
    else:
        print("  FPL off (BCO): every step weighs 1")
    print(
        f"  {r['epochs']} epochs, seed {r['seed']}, final loss {r['final_loss']:.4f},"
        f" {r['train_time_s']:.0f} s"
    )
    print(
        f"  loss curve: {run.output_dir / 'loss.png'}; report: {run.output_dir / 'training.json'}"
    )


def _episode_selection(text: str) -> EpisodeSelection:
    """``--episodes`` of ``train.py policy``: all, first-half or comma-separated indices."""
    if text in ("all", "first-half"):
        return text  # type: ignore[return-value]
    try:
        return [int(i) for i in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be all, first-half or a comma-separated list, got {text!r}"
        ) from None


def _row(values: dict[str, float], units: str) -> str:
    return " ".join(f"{k} {v:7.2f}" for k, v in values.items()) + f"  ({units})"


def build_parser() -> argparse.ArgumentParser:
    """The ``train.py`` / ``fabco-train`` argument parser (each subcommand sets ``run``)."""
    parser = argparse.ArgumentParser(prog="train.py", description="Train FABCO models.")
    commands = parser.add_subparsers(dest="command", required=True)
    dynamics = commands.add_parser("dynamics", help="robot data -> IDM + FDM + report.json")
    dynamics.add_argument("--env", required=True, choices=fabco_envs.task_ids())
    dynamics.add_argument("--output-dir", required=True, type=Path)
    dynamics.add_argument(
        "--dataset-root", type=Path, help="robot-data dataset to read (recorded there if missing)"
    )
    add_config_arguments(dynamics, RobotDataConfig, only=("episodes",))
    add_config_arguments(dynamics, DynamicsTrainingConfig, only=("epochs", "seed"))
    plain = dynamics.add_argument_group(
        "robot data recorded by plain LeRobot (a --dataset-root without FABCO's sidecar)"
    )
    pose = plain.add_mutually_exclusive_group()
    pose.add_argument(
        "--pose-key",
        help=f"feature holding the tool pose {POSE_NAMES} in m, rad (default {DEFAULT_POSE_KEY})",
    )
    pose.add_argument(
        "--joint-positions", help="feature holding the Panda's 7 joint positions (rad; arm tasks)"
    )
    plain.add_argument(
        "--twist-key",
        help=f"feature holding the commanded twist {TWIST_NAMES} in m/s, rad/s "
        f"(default {DEFAULT_TWIST_KEY})",
    )
    dynamics.add_argument(
        "--paper-idm",
        action="store_true",
        help="the paper's IDM (three poses -> commanded twist) instead of the default",
    )
    dynamics.set_defaults(run=_dynamics)
    policy = commands.add_parser("policy", help="labelled demonstrations -> chunking policy")
    policy.add_argument(
        "--dataset-root", required=True, type=Path, help="labelled demonstration dataset"
    )
    policy.add_argument(
        "--repo-id",
        help="Hub dataset (user/name) to pull into --dataset-root unless it is already there",
    )
    policy.add_argument("--output-dir", required=True, type=Path)
    policy.add_argument(
        "--episodes",
        type=_episode_selection,
        default="all",
        help="all, first-half (of each session) or a comma-separated list of episode indices",
    )
    add_config_arguments(
        policy,
        PolicyTrainingConfig,
        only=("fpl", "epochs", "seed", "history", "label_lead", "labels"),
    )
    policy.set_defaults(run=_policy)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python train.py`` and ``fabco-train``; returns the exit status."""
    return run_cli(build_parser(), lambda args: args.run(args), argv)


if __name__ == "__main__":
    raise SystemExit(main())
