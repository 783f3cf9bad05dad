"""``fabco-study``: run the paper's study in simulation (resumable) and write its report.

    fabco-study --tasks peg,circle --subjects 15 --output-dir S --workers 2
    fabco-study --quick --output-dir /tmp/quick        # minutes, a smoke test of the pipeline
    fabco-study --seeds 0,1,2,3,4 --output-dir S       # five populations, one report across them

Rerunning the same command on the same folder resumes: finished cells are never recomputed.
Exit status 0 / 1 (a failure, one line on stderr; ``--debug`` adds the traceback) / 2 (a
usage error).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections.abc import Sequence

from fabco_pipelines.cli_support import (
    UsageError,
    add_config_arguments,
    non_negative_int,
    run_cli,
)
from fabco_study.config import TASKS, StudyConfig
from fabco_study.populations import check_seeds, run_populations
from fabco_study.report import write_report
from fabco_study.results import headline_decidable
from fabco_study.runner import EXECUTORS, RAY_RETRIES, run_stages


def _tasks(text: str) -> tuple[str, ...]:
    tasks = tuple(t.strip() for t in text.split(",") if t.strip())
    if not tasks or any(t not in TASKS for t in tasks):
        raise argparse.ArgumentTypeError(f"tasks must be a comma list of {sorted(TASKS)}")
    return tasks


SEED_HELP = next(f for f in dataclasses.fields(StudyConfig) if f.name == "seed").metadata["help"]


def _seeds(text: str) -> tuple[int, ...]:
    try:
        return check_seeds([int(s) for s in text.split(",") if s.strip()])
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"seeds must be a comma list of distinct integers >= 0 ({error})"
        ) from None


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser (flags and defaults from :class:`StudyConfig`)."""
    parser = argparse.ArgumentParser(prog="fabco-study", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tasks",
        type=_tasks,
        default=StudyConfig.tasks,
        help=f"comma list of {', '.join(TASKS)} (default: {','.join(StudyConfig.tasks)})",
    )
    parser.add_argument(
        "--subjects",
        type=int,
        default=None,
        help=f"default {StudyConfig.full().subjects} (--quick: {StudyConfig.quick().subjects})",
    )
    parser.add_argument("--output-dir", required=True, help="the study folder S")
    parser.add_argument("--workers", type=int, default=1, help="cells run in parallel")
    parser.add_argument("--quick", action="store_true", help="small budgets (a smoke test)")
    parser.add_argument("--executor", choices=EXECUTORS, default="process")
    parser.add_argument(
        "--ray-address",
        default=None,
        help="the Ray cluster to run the cells on, HOST:PORT or auto (--executor ray; "
        "default: RAY_ADDRESS, else a new local Ray with --workers CPUs)",
    )
    parser.add_argument(
        "--retries",
        type=non_negative_int,
        default=RAY_RETRIES,
        help=f"times a Ray cell is run again after its worker died (default: {RAY_RETRIES})",
    )
    add_config_arguments(
        parser,
        StudyConfig,
        only=(
            "paper_faithful",
            "design",
            "subject_model",
            "rollout_start_noise",
            "policy_history",
            "policy_labels",
            "cell_figures",
        ),
    )
    population = parser.add_mutually_exclusive_group()
    population.add_argument(
        "--seed",
        type=non_negative_int,
        default=StudyConfig.seed,
        help=f"{SEED_HELP} (default: {StudyConfig.seed})",
    )
    population.add_argument(
        "--seeds",
        type=_seeds,
        default=None,
        help="comma list of seeds (populations): each a whole study in S/seed_<n>, then one "
        "report across them in S/report (instead of --seed)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _run(args: argparse.Namespace) -> None:
    if args.ray_address is not None and args.executor != "ray":
        raise UsageError("--ray-address needs --executor ray")
    os.environ.setdefault("MUJOCO_GL", "egl")
    preset = StudyConfig.quick if args.quick else StudyConfig.full
    kwargs = {} if args.subjects is None else {"subjects": args.subjects}
    config = dataclasses.replace(
        preset(tasks=args.tasks, seed=args.seed, **kwargs),
        paper_faithful=args.paper_faithful,
        design=args.design,
        rollout_start_noise=args.rollout_start_noise,
        subject_model=args.subject_model,
        policy_history=args.policy_history,
        policy_labels=args.policy_labels,
        cell_figures=args.cell_figures,
    )
    options = {
        "workers": args.workers,
        "executor": args.executor,
        "progress": not args.no_progress,
        "ray_address": args.ray_address,
        "retries": args.retries,
    }
    if args.seeds is not None:
        report = run_populations(config, args.seeds, args.output_dir, **options)
    else:
        run_stages(config, args.output_dir, **options)
        report = write_report(config, args.output_dir)
    decidable, floor = headline_decidable(config)
    if not decidable:
        print(
            f"this sample cannot decide the paper's claims (smallest subject-level p {floor:.2g});"
            " the committed full studies are in results/study/README.md"
        )
    print(f"report: {report}")
    print(f"results: {report.parent / 'results.json'}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study; print where the report is. Returns the exit status: 0 done, 1 a
    failure (one line on stderr), 2 a usage error."""
    return run_cli(build_parser(), _run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
