"""Library docstrings carry no commit hashes and no dates of runs.

A docstring says what the code does, in which units and shapes, and why; a commit hash or
the date of a run is history, which belongs in git and in the ``provenance`` of a results
JSON (:mod:`fabco_pipelines.provenance`), and goes stale the moment the code moves on.
Checked in every module, class, function and attribute docstring (a string right after an
assignment) of the library packages ``fabco_*``; comments and string values in code (hex
colours such as ``"#1f77b4"``, the Hub's 40-hex shas) are not docstrings and are not
checked.

A commit-hash-like token is a word of 7-40 lowercase hex characters holding at least one
digit and one letter, either alone between backticks or after the word "commit" (or
"sha"), possibly as ``NAME=HASH``; an ISO date is ``20YY-MM-DD``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

_HEX = r"(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}"
"""A 7-40 character lowercase hex word with at least one digit and one letter."""
_IN_BACKTICKS = re.compile(rf"(?<![`\w])``?({_HEX})``?(?![`\w])")
_AFTER_COMMIT = re.compile(
    rf"\b(?i:commit|commits|committed|sha)\b[\s:=#(]*(?:[\w.-]+=)?({_HEX})(?![\w])"
)
_ISO_DATE = re.compile(r"(?<!\d)(20\d\d-\d\d-\d\d)(?!\d)")


def history_tokens(text: str) -> list[tuple[int, str]]:
    """The commit-hash-like tokens and ISO dates in ``text`` (module docstring), each as
    ``(line offset from the text's first line, token)``, in order."""
    found = []
    for pattern in (_IN_BACKTICKS, _AFTER_COMMIT, _ISO_DATE):
        for match in pattern.finditer(text):
            start = match.start(1)
            found.append((start, text.count("\n", 0, start), match.group(1)))
    return [(line, token) for _, line, token in sorted(set(found))]


def _docstrings(tree: ast.Module) -> list[ast.Constant]:
    """Every module, class, function and attribute docstring node of ``tree``."""
    found = []
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if not isinstance(body, list):
            continue
        for i, stmt in enumerate(body):
            is_string = (
                isinstance(stmt, ast.Expr)
                and isinstance(stmt.value, ast.Constant)
                and isinstance(stmt.value.value, str)
            )
            if not is_string:
                continue
            opens_a_definition = i == 0 and isinstance(
                node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef
            )
            after_assignment = i > 0 and isinstance(body[i - 1], ast.Assign | ast.AnnAssign)
            if opens_a_definition or after_assignment:
                found.append(stmt.value)
    return found


def library_files() -> list[Path]:
    """Every ``.py`` file of the library packages ``fabco_*`` at the repository root."""
    packages = [p for p in sorted(REPO.glob("fabco_*")) if (p / "__init__.py").is_file()]
    return [f for package in packages for f in sorted(package.rglob("*.py"))]


def docstring_history(path: Path) -> list[str]:
    """``file:line: token`` for each commit-hash-like token or ISO date in the docstrings of
    the Python file at ``path`` (the line of the docstring where it stands)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    name = path.relative_to(REPO) if path.is_relative_to(REPO) else path
    return [
        f"{name}:{node.lineno + offset}: {token}"
        for node in _docstrings(tree)
        for offset, token in history_tokens(node.value)
    ]


def test_the_check_finds_hashes_and_dates() -> None:
    # The usage example benchmarks/before_after.py once had, and the forms around it.
    sample = (
        "Two runs before and after a change.\n\n"
        "    --run cut=outputs/qs_before --commit cut=f696c08 \\\n"
        "    --run after=outputs/study_after --commit after=HEAD\n"
        "Re-run at ``2ac4d9f`` on 2026-01-14; the figures of commit 0123abcdef4567."
    )
    assert history_tokens(sample) == [
        (2, "f696c08"),
        (4, "2ac4d9f"),
        (4, "2026-01-14"),
        (4, "0123abcdef4567"),
    ]


def test_the_check_leaves_units_and_numbers_alone() -> None:
    sample = (
        "Scales (m, rad) of 2.4 mm, 1e-10 rad and 0.25 m/s; ``deadbeef`` (no digit),\n"
        "``1234567`` (no letter), ``ABCDEF1`` (upper case), colour ``#1f77b4``, a 40-hex\n"
        "commit sha, sha256 over the bytes, ``sigma_f``, 2026-1-4, seeds 1000-1009, ``abc12``."
    )
    assert history_tokens(sample) == []


def test_the_check_names_file_and_line(tmp_path: Path) -> None:
    module = tmp_path / "module.py"
    module.write_text(
        '"""A module."""\n\n'
        "COLOUR = '#1f77b4'  # a colour in code, not a docstring\n"
        'LIMIT = 0.2\n"""A limit,\nchosen at ``2ac4d9f``."""\n\n\n'
        "def f():\n"
        '    """As measured on 2026-01-14."""\n'
    )
    assert docstring_history(module) == [
        f"{module}:6: 2ac4d9f",
        f"{module}:10: 2026-01-14",
    ]


def test_library_docstrings_name_no_commits_and_no_dates() -> None:
    files = library_files()
    assert len(files) > 50, files
    problems = [line for path in files for line in docstring_history(path)]
    assert problems == [], "\n".join(problems)
