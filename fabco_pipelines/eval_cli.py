"""Evaluate a trained FABCO policy on the simulated robot from the command line.

    python eval.py --policy outputs/policy/peg --env fabco/PegInsertion-v0 --episodes 10 \\
        --output-dir outputs/eval/peg --reference-dataset outputs/demos/peg

``--policy`` is a folder written by ``python train.py policy`` or a Hub repo id ``user/name``.
Writes ``eval_info.json`` (``per_episode``, ``aggregated.pc_success``) and the path figures to
``--output-dir``. A thin layer over :func:`fabco_pipelines.workflows.evaluate_policy_dir`;
``--episodes`` and ``--seed`` default to :class:`fabco_policies.evaluation.EvaluationConfig`'s.
Exit status 0 / 1 (a failure, one line on stderr) / 2 (a usage error).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import fabco_envs
from fabco_pipelines.cli_support import add_config_arguments, run_cli
from fabco_pipelines.workflows import evaluate_policy_dir
from fabco_policies.evaluation import EVAL_INFO, PATHS_FIGURE, EvaluationConfig


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{1000 * value:.1f} mm"


def build_parser() -> argparse.ArgumentParser:
    """The ``eval.py`` / ``fabco-eval`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="eval.py", description="Roll a FABCO policy out on the simulated robot."
    )
    parser.add_argument("--policy", required=True, help="policy folder or Hub repo id")
    parser.add_argument("--env", required=True, choices=fabco_envs.task_ids())
    parser.add_argument("--output-dir", required=True, type=Path)
    parser.add_argument(
        "--reference-dataset",
        type=Path,
        help="demonstration dataset: its paths are the reference for the Hausdorff distance",
    )
    add_config_arguments(parser, EvaluationConfig)
    return parser


def _evaluate(args: argparse.Namespace) -> None:
    info = evaluate_policy_dir(
        args.policy,
        args.env,
        args.output_dir,
        episodes=args.episodes,
        reference_dataset=args.reference_dataset,
        seed=args.seed,
    )
    print(f"{args.policy} on {args.env}, {args.episodes} episodes:")
    for e in info["per_episode"]:
        outcome = "success" if e["success"] else f"failure ({e['failure']})"
        print(
            f"  episode {e['episode_ix']:3d}  seed {e['seed']:5d}  {outcome:30s}"
            f"  {e['length']:4d} steps  Hausdorff {_mm(e['hausdorff'])}"
        )
    agg = info["aggregated"]
    print(
        f"pc_success {agg['pc_success']:.1f} %  mean Hausdorff {_mm(agg['mean_hausdorff'])}"
        f"  mean length {agg['mean_length']:.1f} steps"
    )
    print(f"results: {args.output_dir / EVAL_INFO}; figures: {args.output_dir / PATHS_FIGURE}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python eval.py`` and ``fabco-eval``; returns the exit status."""
    return run_cli(build_parser(), _evaluate, argv)


if __name__ == "__main__":
    raise SystemExit(main())
