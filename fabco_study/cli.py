"""``fabco-study``: run the paper's study in simulation (resumable) and write its report.

    fabco-study --tasks peg,circle --subjects 15 --output-dir S --workers 2
    fabco-study --quick --output-dir /tmp/quick        # minutes, a smoke test of the pipeline

Rerunning the same command on the same folder resumes: finished cells are never recomputed.
"""

from __future__ import annotations

import argparse
import os
import sys

from fabco_study.cells import EXECUTORS, run_stages
from fabco_study.config import TASKS, StudyConfig
from fabco_study.report import headline_decidable, write_report


def _tasks(text: str) -> tuple[str, ...]:
    tasks = tuple(t.strip() for t in text.split(",") if t.strip())
    if not tasks or any(t not in TASKS for t in tasks):
        raise argparse.ArgumentTypeError(f"tasks must be a comma list of {sorted(TASKS)}")
    return tasks


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    parser = argparse.ArgumentParser(prog="fabco-study", description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=_tasks, default=("peg", "circle"), help="peg,circle")
    parser.add_argument("--subjects", type=int, default=None, help="default 15 (quick: 3)")
    parser.add_argument("--output-dir", required=True, help="the study folder S")
    parser.add_argument("--workers", type=int, default=1, help="cells run in parallel")
    parser.add_argument("--quick", action="store_true", help="small budgets (a smoke test)")
    parser.add_argument("--executor", choices=EXECUTORS, default="process")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the study; print where the report is. Returns the exit status."""
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    preset = StudyConfig.quick if args.quick else StudyConfig.full
    kwargs = {} if args.subjects is None else {"subjects": args.subjects}
    try:
        config = preset(tasks=args.tasks, seed=args.seed, **kwargs)
        run_stages(
            config,
            args.output_dir,
            workers=args.workers,
            executor=args.executor,
            progress=not args.no_progress,
        )
    except (ValueError, RuntimeError) as err:
        print(f"fabco-study: {err}", file=sys.stderr)
        return 2
    report = write_report(config, args.output_dir)
    decidable, floor = headline_decidable(config)
    if not decidable:
        print(
            f"this sample cannot decide the paper's claims (smallest subject-level p {floor:.2g});"
            " the committed full study is results/study/report.md"
        )
    print(f"report: {report}")
    print(f"results: {report.parent / 'results.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
