"""Evaluate a trained FABCO policy on the simulated robot from the command line.

    python eval.py --policy outputs/policy/peg --env fabco/PegInsertion-v0 --episodes 10 \\
        --output-dir outputs/eval/peg --reference-dataset outputs/demos/peg

``--policy`` is a folder written by ``python train.py policy`` or a Hub repo id ``user/name``.
Writes ``eval_info.json`` (``per_episode``, ``aggregated.pc_success``) and the path figures to
``--output-dir``. A thin layer over :func:`fabco_pipelines.workflows.evaluate_policy_dir`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import fabco_envs
from fabco_pipelines.workflows import evaluate_policy_dir
from fabco_policies.evaluation import EVAL_INFO, PATHS_FIGURE


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{1000 * value:.1f} mm"


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python eval.py`` and ``fabco-eval``."""
    parser = argparse.ArgumentParser(
        prog="eval.py", description="Roll a FABCO policy out on the simulated robot."
    )
    parser.add_argument("--policy", required=True, help="policy folder or Hub repo id")
    parser.add_argument("--env", required=True, choices=fabco_envs.ENV_IDS)
    parser.add_argument("--episodes", type=int, default=10, help="evaluation rollouts")
    parser.add_argument("--output-dir", required=True, type=Path)
    parser.add_argument(
        "--reference-dataset",
        type=Path,
        help="demonstration dataset: its paths are the reference for the Hausdorff distance",
    )
    parser.add_argument("--seed", type=int, default=0, help="episode i resets with seed + i")
    args = parser.parse_args(argv)
    try:
        info = evaluate_policy_dir(
            args.policy,
            args.env,
            args.output_dir,
            episodes=args.episodes,
            reference_dataset=args.reference_dataset,
            seed=args.seed,
        )
    except (ValueError, FileNotFoundError) as err:
        sys.exit(f"error: {err}")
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


if __name__ == "__main__":
    main()
