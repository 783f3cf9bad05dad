"""The quick study over several populations, before and after a change, as one JSON.

Each run is a folder written by ``fabco-study --quick --seeds 0,1,2,3,4 --output-dir DIR``
(at the commit being compared: run the one before in a git worktree of that commit). Saved
per task and method: each population's success (the mean over its subjects' policies) and
their mean, with the runs' names, folders and the commit each was made at.

    python benchmarks/quick_study_before_after.py \\
        --run "cut=outputs/qs_before" --commit cut=f696c08 \\
        --run "whole=outputs/qs_after" --commit whole=03d95af \\
        --output results/quick_study_recording.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fabco_pipelines.provenance import provenance


def _run(text: str) -> tuple[str, Path]:
    name, sep, folder = text.partition("=")
    if not sep or not name or not folder:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=STUDY_DIR")
    if not (Path(folder) / "report" / "results.json").is_file():
        raise argparse.ArgumentTypeError(f"{folder}: no report/results.json (fabco-study --seeds)")
    return name, Path(folder)


def study_success(folder: Path) -> dict[str, dict[str, dict]]:
    """``{task: {method: {"per_seed": {seed: success}, "mean": ...}}}`` of a multi-seed study."""
    tasks = json.loads((folder / "report" / "results.json").read_text())["tasks"]
    out: dict[str, dict[str, dict]] = {}
    for task, figures in tasks.items():
        for method, entry in figures["success"].items():
            per_seed = {seed: round(float(v), 4) for seed, v in entry["per_seed"].items()}
            out.setdefault(task, {})[method] = {
                "per_seed": per_seed,
                "mean": float(np.mean(list(per_seed.values()))),
            }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=_run, action="append", required=True, help="NAME=DIR")
    parser.add_argument(
        "--commit", action="append", default=[], help="NAME=SHA: the commit a run was made at"
    )
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args(argv)
    runs = dict(args.run)
    commits = dict(c.partition("=")[::2] for c in args.commit)
    if unknown := sorted(set(commits) - set(runs)):
        parser.error(f"--commit names no --run: {', '.join(unknown)}")
    success: dict[str, dict[str, dict]] = {}
    for name, folder in runs.items():
        for task, methods in study_success(folder).items():
            for method, figures in methods.items():
                success.setdefault(task, {}).setdefault(method, {})[name] = figures
    for task, methods in success.items():
        for method, by_run in methods.items():
            cells = "  ".join(f"{name}: {100 * f['mean']:.0f} %" for name, f in by_run.items())
            print(f"{task:8s} {method:20s} {cells}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "runs": list(runs),
        "folders": {name: str(folder) for name, folder in runs.items()},
        "commits": {name: commits.get(name) for name in runs},
        "success": success,
        "provenance": provenance(),
    }
    args.output.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
