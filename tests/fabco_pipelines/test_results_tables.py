"""Every generated table in the README and docs/ agrees with the committed JSON it reads."""

from __future__ import annotations

from pathlib import Path

import pytest

from fabco_pipelines import results_tables
from fabco_pipelines.results_tables import documents, render, stale_blocks


def test_every_generated_table_matches_its_json() -> None:
    assert stale_blocks(documents()) == []


def test_a_table_edited_by_hand_is_found_and_rewritten(tmp_path: Path, monkeypatch) -> None:
    name = next(iter(results_tables.TABLES))
    page = tmp_path / "page.md"
    page.write_text(f"intro\n<!-- results-table: {name} -->\n| typed | by hand |\n"
                    "<!-- end results-table -->\nafter\n")  # fmt: skip
    monkeypatch.setattr(results_tables, "REPO", tmp_path)
    assert stale_blocks([page]) == [f"page.md: table {name}"]
    fresh = render(page.read_text())
    assert "typed" not in fresh and fresh.startswith("intro\n") and fresh.endswith("after\n")
    page.write_text(fresh)
    assert stale_blocks([page]) == []


def test_an_unknown_table_is_named() -> None:
    with pytest.raises(ValueError, match="unknown results table 'nope'"):
        render("<!-- results-table: nope -->\nx\n<!-- end results-table -->", "doc.md")
