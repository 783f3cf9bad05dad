"""Train FABCO models from the command line.

    python train.py dynamics --env fabco/PegInsertion-v0 --output-dir outputs/dynamics/peg
    python train.py policy --dataset-root outputs/demos/peg --output-dir outputs/policy/peg

Everything here is a thin layer over :mod:`fabco_pipelines.workflows`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import fabco_envs
from fabco_datasets.hub import pull_dataset
from fabco_pipelines.workflows import train_dynamics_models, train_policy_from_dataset


def _dynamics(args: argparse.Namespace) -> None:
    run = train_dynamics_models(
        args.env,
        args.output_dir,
        episodes=args.episodes,
        seed=args.seed,
        dataset_root=args.dataset_root,
        epochs=args.epochs,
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
    timing = report["timing_s"]
    print(f"  time: robot data {timing['robot_data']:.0f} s, training {timing['training']:.0f} s")
    print(f"  report: {run.output_dir / 'report.json'}")


def _policy(args: argparse.Namespace) -> None:
    root = args.dataset_root
    if args.repo_id is not None and not (root / "meta" / "info.json").is_file():
        print(f"pulling {args.repo_id} into {root}")
        pull_dataset(args.repo_id, root)
    episodes = args.episodes
    if episodes not in ("all", "first-half"):
        try:
            episodes = [int(i) for i in episodes.split(",")]
        except ValueError:
            raise ValueError(
                f"--episodes must be all, first-half or a comma-separated list, got {episodes!r}"
            ) from None
    run = train_policy_from_dataset(
        root,
        args.output_dir,
        fpl=not args.fpl_off,
        episodes=episodes,
        seed=args.seed,
        epochs=args.epochs,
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


def _row(values: dict[str, float], units: str) -> str:
    return " ".join(f"{k} {v:7.2f}" for k, v in values.items()) + f"  ({units})"


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python train.py`` and ``fabco-train``."""
    parser = argparse.ArgumentParser(prog="train.py", description="Train FABCO models.")
    commands = parser.add_subparsers(dest="command", required=True)
    dynamics = commands.add_parser("dynamics", help="robot data -> IDM + FDM + report.json")
    dynamics.add_argument("--env", required=True, choices=fabco_envs.ENV_IDS)
    dynamics.add_argument("--output-dir", required=True, type=Path)
    dynamics.add_argument("--episodes", type=int, default=200, help="random references to record")
    dynamics.add_argument("--epochs", type=int, default=100)
    dynamics.add_argument("--seed", type=int, default=0)
    dynamics.add_argument(
        "--dataset-root", type=Path, help="robot-data dataset to read (recorded there if missing)"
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
        "--no-fpl",
        dest="fpl_off",
        action="store_true",
        help="no feasibility-aware policy learning: every weight 1 (BCO)",
    )
    policy.add_argument(
        "--episodes",
        default="all",
        help="all, first-half (of each session) or a comma-separated list of episode indices",
    )
    policy.add_argument("--seed", type=int, default=0)
    policy.add_argument("--epochs", type=int, help="training epochs (default: the trainer's)")
    policy.set_defaults(run=_policy)
    args = parser.parse_args(argv)
    try:
        args.run(args)
    except ValueError as err:
        sys.exit(f"error: {err}")


if __name__ == "__main__":
    main()
