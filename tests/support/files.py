"""What a folder holds, to check that a command left it as it was."""

from __future__ import annotations

import hashlib
from pathlib import Path


def file_hashes(root: Path, pattern: str = "*") -> dict[str, str]:
    """``{relative path: sha256}`` of every file under ``root`` matching ``pattern`` (a
    ``Path.glob`` pattern; ``*``: all of them, hidden ones included, at any depth)."""
    paths = root.rglob("*") if pattern == "*" else root.glob(pattern)
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(paths)
        if p.is_file()
    }
