"""The files a study cell reads from its study folder and the files it writes there.

A cell run where the driver's study folder is not (a Ray worker on another node, no shared
filesystem) gets its inputs as :data:`Files`, runs in a temporary study folder of its own
(:func:`run_cell_detached`) and returns every file it wrote or changed, which the driver
writes into its folder (:func:`unpack`). The cell's JSON result is one of those files. The
JSON files a cell writes name the folders it used (a report's ``dataset``, ``robot_data``);
in the files that travel back the temporary folder is written as :data:`STUDY_MARKER`, which
:func:`unpack` turns into the driver's folder, so a cell that ran detached leaves exactly
what it leaves when run in the driver's folder.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from fabco_study.cells import Cell, estimator_folder, run_cell, session_of
from fabco_study.config import StudyConfig

Files = dict[str, bytes]
"""File contents by POSIX path relative to a study folder."""
STUDY_MARKER = "{fabco-study-folder}"
"""Stands for the study folder in the JSON files a detached cell sends back."""


def _relocate(files: Files, old: str, new: str) -> Files:
    """``files`` with ``old`` (a folder, as JSON writes it) replaced by ``new`` in the JSON
    files; other files unchanged."""
    old_json, new_json = (json.dumps(str(x))[1:-1].encode() for x in (old, new))
    return {
        name: data.replace(old_json, new_json) if name.endswith(".json") else data
        for name, data in files.items()
    }


def cell_inputs(cell: Cell, config: StudyConfig, root: Path) -> list[Path]:
    """The files and folders of study folder ``root`` that ``cell`` reads (they exist once
    the earlier stages are finished; a dynamics cell reads its own folder when it holds
    models to reuse)."""
    dynamics = Cell("dynamics", cell.task).folder(root)
    if cell.stage == "dynamics":
        return [dynamics]
    if cell.stage == "sessions":
        order = config.subject_orders()[cell.subject] if cell.subject is not None else ()
        earlier = [
            Cell("sessions", cell.task, cell.subject, condition, period=period).folder(root)
            for period, condition in enumerate(order[: cell.period])
        ]
        models = estimator_folder(config, root, cell.task)
        # The models' files, not the robot data they were trained on (a subfolder).
        model_files = sorted(p for p in models.glob("*") if p.is_file())
        return [*model_files, *earlier]
    session = session_of(cell).folder(root)
    if cell.stage == "policies":
        return [session]
    policy = Cell("policies", cell.task, cell.subject, cell.condition, cell.variant, cell.period)
    return [policy.result_path(root), policy.folder(root), session]


def pack(root: Path, paths: list[Path]) -> Files:
    """Every file at or under ``paths`` (inside ``root``; absent ones skipped)."""
    files: Files = {}
    for path in paths:
        found = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
        for file in found:
            files[file.relative_to(root).as_posix()] = file.read_bytes()
    return files


def unpack(files: Files, root: Path) -> None:
    """Write ``files`` into study folder ``root``, each atomically (a reader never sees half
    a file), with :data:`STUDY_MARKER` in JSON files read as ``root``; a cell's JSON result
    last, since its presence marks the cell finished."""
    root = Path(root)
    files = _relocate(files, STUDY_MARKER, str(root))
    for name in sorted(files, key=lambda n: n.startswith("cells/")):
        path = root / name
        if not path.resolve().is_relative_to(root.resolve()):
            raise ValueError(f"cell output {name!r} is outside the study folder {root}")
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
        partial.write_bytes(files[name])
        os.replace(partial, path)


def run_cell_detached(cell: Cell, config: StudyConfig, *inputs: Files) -> Files:
    """Run ``cell`` in a temporary study folder holding the files of ``inputs``.

    Returns:
        every file the cell wrote or changed (its JSON result among them), by path relative
        to the study folder, the temporary folder written as :data:`STUDY_MARKER` in JSON
        files.
    """
    with tempfile.TemporaryDirectory(prefix="fabco-cell-") as tmp:
        root = Path(tmp)
        for files in inputs:
            unpack(files, root)
        before = pack(root, [root])
        run_cell(cell, config, root)
        written = pack(root, [root])
    changed = {name: data for name, data in written.items() if before.get(name) != data}
    return _relocate(changed, str(root), STUDY_MARKER)
