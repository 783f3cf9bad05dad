"""Tables in the README and ``docs/`` generated from the committed JSON under ``results/``.

A markdown file holds a generated table between two markers::

    <!-- results-table: NAME -->
    ...the table, written by this module...
    <!-- end results-table -->

``NAME`` is one of :data:`TABLES`, each a function of the JSON files it reads. ``python -m
fabco_pipelines.results_tables`` rewrites every such block in ``README.md`` and ``docs/``;
``--check`` changes nothing and exits 1 naming each block that differs from what its JSON
gives (the test suite runs it), so a figure cannot go stale by hand.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

from fabco_pipelines.provenance import REPO

RESULTS = REPO / "results"
BLOCK = re.compile(
    r"(<!-- results-table: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end results-table -->)",
    re.DOTALL,
)


def _load(name: str) -> dict:
    return json.loads((RESULTS / name).read_text())


def _pct(successes: int, total: int) -> str:
    return f"{100 * successes / total:.0f} % ({successes}/{total})"


def corner_families() -> str:
    """Per robot and recording: success over the corner grid, its lowest cell, the largest
    final distance from the goal's axis."""
    lines = [
        "| robot | recording | trainer | cells | success | lowest cell | largest off-axis (mm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for robot, name in (("v0 (tool point)", "corner_families_v0.json"),
                        ("v1 (arm)", "corner_families_v1.json")):  # fmt: skip
        data = _load(name)
        for key in data["summary"]:
            recording, variant = key.split("/")
            cells = [
                c for c in data["cells"] if (c["recording"], c["variant"]) == (recording, variant)
            ]
            successes = sum(c["successes"] for c in cells)
            total = sum(c["rollouts"] for c in cells)
            lowest = min(cells, key=lambda c: c["successes"] / c["rollouts"])
            lines.append(
                f"| {robot} | {recording} | {variant} | {len(cells)} | {_pct(successes, total)} | "
                f"{lowest['successes']}/{lowest['rollouts']} | "
                f"{max(c['off_axis_mm_max'] for c in cells):.1f} |"
            )
    return "\n".join(lines)


def corner_ablation() -> str:
    """One part of the trainer changed at a time on some corner cells (v0), beside the
    default trainer on the same cells of the grid."""
    ablation = _load("corner_ablation_v0.json")["cells"]
    keys = {(c["height_m"], c["azimuth_deg"], c["corner"]) for c in ablation}
    default = [
        c for c in _load("corner_families_v0.json")["cells"]
        if (c["height_m"], c["azimuth_deg"], c["corner"]) in keys
        and (c["recording"], c["variant"]) == ("whole", "default")
    ]  # fmt: skip
    lines = [
        "| trainer | cells | success | off-axis mean (mm) | off-axis max (mm) |",
        "|---|---|---|---|---|",
    ]
    variants = ["default", *dict.fromkeys(c["variant"] for c in ablation)]
    for variant in variants:
        cells = (
            default if variant == "default" else [c for c in ablation if c["variant"] == variant]
        )
        successes = sum(c["successes"] for c in cells)
        total = sum(c["rollouts"] for c in cells)
        mean = sum(c["off_axis_mm_mean"] for c in cells) / len(cells)
        lines.append(
            f"| {variant} | {len(cells)} | {_pct(successes, total)} | {mean:.1f} | "
            f"{max(c['off_axis_mm_max'] for c in cells):.1f} |"
        )
    return "\n".join(lines)


def quick_study_recording() -> str:
    """The quick study before and after recordings kept the whole demonstration: per task
    and method, the mean success over the populations and each population's."""
    data = _load("quick_study_recording.json")
    lines = [
        "| task | method | " + " | ".join(data["runs"]) + " |",
        "|---|---|" + "---|" * len(data["runs"]),
    ]
    for task, methods in data["figures"].items():
        for method, runs in methods.items():
            cells = [
                f"{100 * runs[r]['mean']:.0f} % ("
                + ", ".join(f"{100 * v:.0f}" for v in runs[r]["per_seed"].values())
                + ")"
                for r in data["runs"]
            ]
            lines.append(f"| {task} | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sanity_recording() -> str:
    """The sanity check (feasible scripted demonstrations) before and after: success and
    Hausdorff distance per task."""
    data = _load("sanity_recording.json")
    lines = [
        "| task | " + " | ".join(data["runs"]) + " |",
        "|---|" + "---|" * len(data["runs"]),
    ]
    for task, runs in data["figures"].items():
        cells = [
            f"{runs[r]['pc_success']:.0f} %, {runs[r]['mean_hausdorff_mm']:.1f} mm"
            for r in data["runs"]
        ]
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


TABLES: dict[str, Callable[[], str]] = {
    "corner-families": corner_families,
    "corner-ablation": corner_ablation,
    "quick-study-recording": quick_study_recording,
    "sanity-recording": sanity_recording,
}


def documents(repo: Path = REPO) -> list[Path]:
    """The markdown files that may hold generated tables: the README and ``docs/``."""
    return [repo / "README.md", *sorted((repo / "docs").rglob("*.md"))]


def render(text: str, where: str = "") -> str:
    """``text`` with every results-table block filled from its JSON; ``ValueError`` names an
    unknown table."""

    def fill(match: re.Match) -> str:
        name = match["name"]
        if name not in TABLES:
            raise ValueError(f"{where}: unknown results table {name!r} (one of {sorted(TABLES)})")
        return f"{match[1]}{TABLES[name]()}\n{match[4]}"

    return BLOCK.sub(fill, text)


def stale_blocks(paths: list[Path]) -> list[str]:
    """``path: table NAME`` for each block whose text differs from what its JSON gives."""
    stale = []
    for path in paths:
        text = path.read_text()
        fresh = render(text, str(path))
        for old, new in zip(BLOCK.finditer(text), BLOCK.finditer(fresh), strict=True):
            if old["body"] != new["body"]:
                stale.append(f"{path.relative_to(REPO)}: table {old['name']}")
    return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if stale")
    args = parser.parse_args(argv)
    paths = documents()
    try:
        stale = stale_blocks(paths)
    except (ValueError, OSError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.check:
        for entry in stale:
            print(f"stale: {entry} (python -m fabco_pipelines.results_tables)", file=sys.stderr)
        return 1 if stale else 0
    for path in paths:
        text = path.read_text()
        fresh = render(text, str(path))
        if fresh != text:
            path.write_text(fresh)
            print(f"wrote {path.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
