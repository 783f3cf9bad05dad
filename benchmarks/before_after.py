"""Two runs of the same benchmark, before and after a change, as one JSON.

``study``: each run is a folder written by ``fabco-study --quick --seeds 0,1,2,3,4
--output-dir DIR``; saved per task and method, each population's success (the mean over its
subjects' policies) and their mean. ``fpl``: each run is a folder written by ``fabco-study
--seed N --output-dir DIR`` (one population); saved per task, subjects' condition and data
(full, first half), the rollouts' successes with FPL and without it. ``sanity``: each run
is the ``sanity.json`` of ``benchmarks/fpl_ablation.py --sanity``; saved per task, the
success and Hausdorff distance. Run the one before in a git worktree of that commit;
``--commit NAME=SHA`` records where each was made.

    python benchmarks/before_after.py study \\
        --run cut=outputs/qs_before --commit cut=BEFORE_SHA \\
        --run whole=outputs/qs_after --commit whole=AFTER_SHA \\
        --output results/quick_study_recording.json
    python benchmarks/before_after.py fpl \\
        --run before=outputs/study_before --commit before=BEFORE_SHA \\
        --run after=outputs/study_after --commit after=HEAD \\
        --output results/fpl_study_feasibility.json
    python benchmarks/before_after.py sanity \\
        --run cut=outputs/sanity_before/sanity.json --commit cut=BEFORE_SHA \\
        --run whole=outputs/sanity_after/sanity.json --commit whole=AFTER_SHA \\
        --output results/sanity_recording.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fabco_pipelines.provenance import provenance


def _run(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=PATH")
    if not Path(path).exists():
        raise argparse.ArgumentTypeError(f"{path}: no such file or folder")
    return name, Path(path)


def study_success(folder: Path) -> dict[str, dict[str, dict]]:
    """``{task: {method: {"per_seed": {seed: success}, "mean": ...}}}`` of a multi-seed study."""
    results = folder / "report" / "results.json"
    if not results.is_file():
        raise SystemExit(f"{folder}: no report/results.json (fabco-study --seeds ...)")
    tasks = json.loads(results.read_text())["tasks"]
    out: dict[str, dict[str, dict]] = {}
    for task, figures in tasks.items():
        for method, entry in figures["success"].items():
            per_seed = {seed: round(float(v), 4) for seed, v in entry["per_seed"].items()}
            out.setdefault(task, {})[method] = {
                "per_seed": per_seed,
                "mean": float(np.mean(list(per_seed.values()))),
            }
    return out


def fpl_figures(folder: Path) -> dict[str, dict]:
    """``{task: {condition: {data: {"fpl", "no_fpl": {"successes", "trials"}}}}}`` of a
    one-population study's report (``report/results.json``)."""
    results = folder / "report" / "results.json"
    if not results.is_file():
        raise SystemExit(f"{folder}: no report/results.json (fabco-study --seed N ...)")
    out: dict[str, dict] = {}
    for task, figures in json.loads(results.read_text())["tasks"].items():
        for condition, by_data in figures["fpl"].items():
            for data, entry in by_data.items():
                out.setdefault(task, {}).setdefault(condition, {})[data] = {
                    name: {k: entry[key][k] for k in ("successes", "trials")}
                    for name, key in (("fpl", "fabco"), ("no_fpl", "fabco-no-fpl"))
                }
    return out


def sanity_figures(path: Path) -> dict[str, dict]:
    """``{task: {"pc_success", "mean_hausdorff_mm", "failures"}}`` of a ``sanity.json``."""
    rows = json.loads(path.read_text())["rows"]
    return {
        r["task"]: {k: r[k] for k in ("pc_success", "mean_hausdorff_mm", "failures")} for r in rows
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=("study", "fpl", "sanity"))
    parser.add_argument("--run", type=_run, action="append", required=True, help="NAME=PATH")
    parser.add_argument(
        "--commit", action="append", default=[], help="NAME=SHA: the commit a run was made at"
    )
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args(argv)
    runs = dict(args.run)
    commits = dict(c.partition("=")[::2] for c in args.commit)
    if unknown := sorted(set(commits) - set(runs)):
        parser.error(f"--commit names no --run: {', '.join(unknown)}")
    figures: dict[str, dict] = {}
    for name, path in runs.items():
        if args.kind == "study":
            for task, methods in study_success(path).items():
                for method, entry in methods.items():
                    figures.setdefault(task, {}).setdefault(method, {})[name] = entry
        elif args.kind == "fpl":
            for task, conditions in fpl_figures(path).items():
                for condition, by_data in conditions.items():
                    for data, entry in by_data.items():
                        figures.setdefault(task, {}).setdefault(condition, {}).setdefault(data, {})[
                            name
                        ] = entry
        else:
            for task, entry in sanity_figures(path).items():
                figures.setdefault(task, {})[name] = entry
    for task, entries in figures.items():
        print(task, json.dumps(entries))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "runs": list(runs),
        "folders": {name: str(folder) for name, folder in runs.items()},
        "commits": {name: commits.get(name) for name in runs},
        "kind": args.kind,
        "figures": figures,
        "provenance": provenance(),
    }
    args.output.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
