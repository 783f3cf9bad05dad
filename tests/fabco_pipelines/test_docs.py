"""The README and ``docs/`` stay a reference: their relative links resolve, and outside the
generated tables they quote no commit hash and no date (what was run when belongs in the
JSON under ``results/`` and in the history, not in prose)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from fabco_pipelines.results_tables import BLOCK, REPO, documents

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
HASH_IN_BACKTICKS = re.compile(r"`([0-9a-f]{7,40})`")
HASH_AFTER_COMMIT = re.compile(r"\bcommits?\s+\(?`?([0-9a-f]{7,40})\b", re.IGNORECASE)
ISO_DATE = re.compile(r"\b\d{4}-(0[1-9]|1[0-2])-(0[1-9]|[12]\d|3[01])\b")


def _pages() -> list[Path]:
    return [*documents(), REPO / "CHANGELOG.md"]


def _prose(path: Path) -> str:
    """The page without its generated tables."""
    return BLOCK.sub("", path.read_text())


def _is_hash(token: str) -> bool:
    # a hex word of letters only (``decade``, ``facade``) or digits only is no hash
    return bool(re.search(r"\d", token)) and bool(re.search(r"[a-f]", token))


def commit_hashes(text: str) -> list[str]:
    """Tokens in ``text`` that look like commit hashes."""
    found = [m[1] for m in HASH_IN_BACKTICKS.finditer(text)]
    found += [m[1] for m in HASH_AFTER_COMMIT.finditer(text)]
    return [t for t in found if _is_hash(t)]


def dates(text: str) -> list[str]:
    return [m[0] for m in ISO_DATE.finditer(text)]


def test_the_finders_catch_hashes_and_dates_and_leave_the_rest() -> None:
    assert commit_hashes("made at `8c249b8`, then at commit 3bb8c0cd1") == ["8c249b8", "3bb8c0cd1"]
    assert commit_hashes("colour `#a1b2c3`, `decade`, `1234567`, `fabco_envs`") == []
    assert dates("run on 2026-12-18; 2026-13-01 and 1e-15 are not dates") == ["2026-12-18"]


@pytest.mark.parametrize("path", _pages(), ids=lambda p: str(p.relative_to(REPO)))
def test_no_commit_hash_or_date_outside_generated_tables(path: Path) -> None:
    text = _prose(path)
    assert commit_hashes(text) == [], f"{path.name}: commit hashes in prose"
    assert dates(text) == [], f"{path.name}: dates in prose"


@pytest.mark.parametrize("path", _pages(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(path: Path) -> None:
    broken = []
    for target in LINK.findall(path.read_text()):
        if re.match(r"[a-z][a-z+.-]*:", target) or target.startswith("#"):
            continue  # a URL or an anchor on the same page
        file = (path.parent / target.split("#", 1)[0]).resolve()
        if not file.exists() or REPO.resolve() not in file.parents:
            broken.append(target)
    assert broken == [], f"{path.name}: links to nothing in the repository"
