"""Where a measured figure came from: what a results JSON records beside its figures.

A benchmark that writes under ``results/`` stores :func:`provenance` next to its figures
(``"provenance": {...}``): the commit it ran at (with ``-dirty`` when the working tree had
uncommitted changes), the UTC date, the machine (processor count, platform) and the command
line that made it, so a reader can re-run it and compare.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def git_commit(repo: Path = REPO) -> str | None:
    """The checked-out commit of ``repo`` (``-dirty`` appended when tracked files differ from
    it), or None outside a git checkout."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True, text=True, check=True, timeout=10,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, check=True, timeout=10,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("-dirty" if dirty else "")


def provenance(argv: list[str] | None = None) -> dict[str, Any]:
    """Commit, UTC date (ISO 8601), machine and command (``argv``, default ``sys.argv``)."""
    argv = sys.argv if argv is None else argv
    return {
        "commit": git_commit(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "command": shlex.join(["python", *argv]),
    }


def write_results(
    path: Path, result: dict[str, Any], script: str, argv: list[str] | None = None
) -> None:
    """Write ``result`` and its :func:`provenance` (the command: ``script`` with ``argv``,
    default ``sys.argv[1:]``) as JSON to ``path``, and say so on stdout."""
    command = [script, *(sys.argv[1:] if argv is None else argv)]
    path.write_text(json.dumps(result | {"provenance": provenance(command)}, indent=2) + "\n")
    print(f"wrote {path}")
