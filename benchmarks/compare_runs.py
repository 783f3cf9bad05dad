"""Compare two runs of the same commands: a study folder's cells, or dynamics reports.

    python benchmarks/compare_runs.py study BEFORE_DIR AFTER_DIR
    python benchmarks/compare_runs.py dynamics BEFORE/report.json AFTER/report.json

Used to show that a refactor changed no number: every JSON value is compared (floats to a
relative 1e-9), except wall-clock timings and the run's own folder names. Prints one line
per cell (``same`` or the differing keys with both values) and a summary; exits 1 if
anything differs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

IGNORED_KEYS = {"timing_s", "train_time_s", "time_s", "wall_s", "seconds"}
"""Wall-clock figures: they differ between any two runs."""


def _normalise(value: Any, root: str) -> Any:
    if isinstance(value, str):
        return value.replace(root, "<run>")
    if isinstance(value, dict):
        return {k: _normalise(v, root) for k, v in value.items() if k not in IGNORED_KEYS}
    if isinstance(value, list):
        return [_normalise(v, root) for v in value]
    return value


def differences(a: Any, b: Any, where: str = "") -> list[str]:
    """The paths at which two JSON values differ, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                out.append(f"{where}/{key}: only in {'after' if key in b else 'before'}")
            else:
                out += differences(a[key], b[key], f"{where}/{key}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in differences(x, y, f"{where}[{i}]")
        ]
    if isinstance(a, float) and isinstance(b, float):
        same = math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or (math.isnan(a) and math.isnan(b))
        return [] if same else [f"{where}: {a!r} -> {b!r}"]
    return [] if a == b else [f"{where}: {a!r} -> {b!r}"]


def _load(path: Path, root: Path) -> Any:
    return _normalise(json.loads(path.read_text()), str(root))


def compare_studies(before: Path, after: Path) -> int:
    """Print the per-cell comparison of two study folders; return the number that differ."""
    cells_a = {p.relative_to(before): p for p in (before / "cells").rglob("*.json")}
    cells_b = {p.relative_to(after): p for p in (after / "cells").rglob("*.json")}
    differing = 0
    for rel in sorted(set(cells_a) | set(cells_b)):
        if rel not in cells_a or rel not in cells_b:
            print(f"{rel}: only in {'after' if rel in cells_b else 'before'}")
            differing += 1
            continue
        diffs = differences(_load(cells_a[rel], before), _load(cells_b[rel], after))
        print(f"{rel}: {'same' if not diffs else f'{len(diffs)} differences'}")
        for line in diffs[:10]:
            print(f"    {line}")
        differing += bool(diffs)
    print(f"{len(set(cells_a) | set(cells_b))} cells, {differing} differ")
    return differing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=("study", "dynamics"))
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.kind == "study":
        return 1 if compare_studies(args.before, args.after) else 0
    diffs = differences(
        _load(args.before, args.before.parent), _load(args.after, args.after.parent)
    )
    for line in diffs:
        print(line)
    print("same" if not diffs else f"{len(diffs)} differences")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
