"""Argument types and path checks shared by the command-line tools (usage errors: exit 2)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def positive_int(text: str) -> int:
    """An ``argparse`` type: an integer >= 1 (``--episodes -3`` is a usage error naming -3)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as a ``Path`` after checking, before any work, that it can be written: it is
    a folder or absent, and its nearest existing ancestor is a writable folder. Raises
    ``ValueError`` naming ``what`` and the path otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} is a file, not a folder")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{what} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path} is not writable ({existing} is read-only for this user)")
    return path
