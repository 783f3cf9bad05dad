"""``validate_dataset`` accepts exactly what loads: over a family of corruptions of a small
real dataset (written by the toolkit's writer, two commits, so two data files), a dataset it
finds valid loads in full with plain ``LeRobotDataset`` and with ``load_episodes``, and each
problem it reports names the file and the field."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import huggingface_hub.constants
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets import LeRobotDataset

from fabco_datasets.episodes import load_episodes
from fabco_datasets.validation import validate_dataset

from support.dataset_factory import write_fabco_dataset

REPO = "fabco/corrupted"
D0, D1 = "data/chunk-000/file-000.parquet", "data/chunk-000/file-001.parquet"
E1 = "meta/episodes/chunk-000/file-001.parquet"
INFO, SIDECAR, TASKS, STATS = (
    "meta/info.json",
    "meta/fabco.json",
    "meta/tasks.parquet",
    "meta/stats.json",
)
Corruption = Callable[[Path], None]


def _json(rel: str, edit: Callable[[dict], object]) -> Corruption:
    def corrupt(root: Path) -> None:
        data = json.loads((root / rel).read_text())
        edit(data)
        (root / rel).write_text(json.dumps(data))

    return corrupt


def _info(key: str, value: object = None, *, drop: bool = False) -> Corruption:
    return _json(INFO, (lambda d: d.pop(key)) if drop else (lambda d: d.update({key: value})))


def _table(edit: Callable[[pa.Table], pa.Table], *rels: str) -> Corruption:
    def corrupt(root: Path) -> None:
        for rel in rels or (D0, D1):
            pq.write_table(edit(pq.read_table(root / rel)), root / rel)

    return corrupt


def _column(key: str, values: Callable[[pa.ChunkedArray], pa.Array], *rels: str) -> Corruption:
    def edit(table: pa.Table) -> pa.Table:
        return table.set_column(table.column_names.index(key), key, values(table[key]))

    return _table(edit, *rels)


def _first_list_short(column: pa.ChunkedArray) -> pa.Array:
    rows = column.to_pylist()
    return pa.array([rows[0][:-1], *rows[1:]], pa.list_(pa.float32()))


def _shifted(by: float, type_: pa.DataType) -> Callable[[pa.ChunkedArray], pa.Array]:
    return lambda column: pa.array(np.asarray(column) + by, type_)


def _renumber(root: Path) -> None:
    _column("episode_index", lambda c: pa.array(np.full(len(c), 3), pa.int64()), D1)(root)
    _column("episode_index", lambda c: pa.array([3], pa.int64()), E1)(root)
    _json(SIDECAR, lambda s: s["episodes"].update({"3": s["episodes"].pop("1")}))(root)


def _extra_column(table: pa.Table) -> pa.Table:
    return table.append_column("junk", pa.array(np.zeros(table.num_rows), pa.float32()))


def _null_first(column: pa.ChunkedArray) -> pa.Array:
    return pa.array([None, *column.to_pylist()[1:]], column.type)


CORRUPTIONS: dict[str, tuple[Corruption, str | None]] = {
    # name: (corruption, a field the problems name; None: still valid, must load)
    "untouched": (lambda root: None, None),
    "stray text file": (lambda root: (root / "notes.txt").write_text("x"), None),
    "stray file in data/": (lambda root: (root / "data/chunk-000/README").write_text("x"), None),
    "stray json in meta/": (lambda root: (root / "meta/extra.json").write_text("{}"), None),
    "stats.json missing": (lambda root: (root / STATS).unlink(), None),
    "timestamps offset by 1 s": (_column("timestamp", _shifted(1.0, pa.float32())), None),
    "fps a float": (_info("fps", 20.0), None),
    "optional info fields missing": (
        _json(INFO, lambda d: [d.pop(k) for k in ("data_path", "chunks_size", "robot_type")]),
        None,
    ),
    "copy of a data file": (
        lambda root: shutil.copy(root / D1, root / "data/chunk-000/file-001 copy.parquet"),
        "index",
    ),
    "episode renumbered": (_renumber, "episode_index"),
    "episode renumbered in the data only": (
        _column("episode_index", lambda c: pa.array(np.full(len(c), 3), pa.int64()), D1),
        "episode_index",
    ),
    "data file missing": (lambda root: (root / D1).unlink(), "total_episodes"),
    "episode missing from meta/episodes": (lambda root: (root / E1).unlink(), "episode_index"),
    "meta/episodes missing": (lambda root: shutil.rmtree(root / "meta/episodes"), "episodes"),
    "episode missing from the sidecar": (
        _json(SIDECAR, lambda s: s["episodes"].pop("1")),
        "episodes",
    ),
    "tasks.parquet missing": (lambda root: (root / TASKS).unlink(), "tasks"),
    "task_index without a task": (
        _column("task_index", lambda c: pa.array(np.full(len(c), 4), pa.int64()), D1),
        "task_index",
    ),
    "action dropped from one file": (_table(lambda t: t.drop_columns(["action"]), D1), "action"),
    "index dropped from one file": (_table(lambda t: t.drop_columns(["index"]), D1), "index"),
    "a column not in info.json": (_table(_extra_column, D1), "junk"),
    "a feature of info.json in no file": (
        _json(INFO, lambda d: d["features"].update(junk={"dtype": "float32", "shape": [1]})),
        "junk",
    ),
    "float64 feasibility in one file": (
        _column("feasibility", lambda c: c.cast(pa.float64()), D1),
        "feasibility",
    ),
    "int32 frame_index": (_column("frame_index", lambda c: c.cast(pa.int32())), "frame_index"),
    # What LeRobot's merge_datasets writes: list types, every list of the feature's width.
    "state lists of one width as list type": (
        _column("observation.state", lambda c: c.cast(pa.list_(pa.float32())), D1),
        None,
    ),
    "a state list one value short": (
        _column("observation.state", _first_list_short, D1),
        "observation.state",
    ),
    "a null action": (_column("action", _null_first, D1), "action"),
    "frame index gap": (
        _column("frame_index", lambda c: pa.array([0, 1, 3, 4], pa.int64()), D0),
        "frame_index",
    ),
    "timestamps inconsistent with fps": (
        _column("timestamp", lambda c: pa.array(np.asarray(c) * 2, pa.float32())),
        "timestamp",
    ),
    "index offset": (_column("index", _shifted(5, pa.int64())), "index"),
    "episode length in meta/episodes": (
        _column("length", lambda c: pa.array([5], c.type), E1),
        "length",
    ),
    "fps a string": (_info("fps", "20"), "fps"),
    "fps missing": (_info("fps", drop=True), "fps"),
    "total_episodes missing": (_info("total_episodes", drop=True), "total_episodes"),
    "total_episodes too many": (_info("total_episodes", 3), "total_episodes"),
    "total_frames missing": (_info("total_frames", drop=True), "total_frames"),
    "total_frames wrong": (_info("total_frames", 99), "total_frames"),
    "total_tasks missing": (_info("total_tasks", drop=True), "total_tasks"),
    "features missing": (_info("features", drop=True), "features"),
    "a feature that is not an object": (
        _json(INFO, lambda d: d["features"].update(action="float32")),
        "action",
    ),
    "a feature without a shape": (
        _json(INFO, lambda d: d["features"]["action"].pop("shape")),
        "action",
    ),
    "codebase_version missing": (_info("codebase_version", drop=True), "codebase_version"),
    "codebase_version v2.1": (_info("codebase_version", "v2.1"), "codebase_version"),
    "codebase_version a number": (_info("codebase_version", 3), "codebase_version"),
    "stats.json garbage": (lambda root: (root / STATS).write_text("garbage{"), "stats"),
    "a data file garbage": (lambda root: (root / D1).write_bytes(b"junk"), "parquet"),
}


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two demonstrations of 4 and 3 frames, committed one at a time by the writer."""
    root = write_fabco_dataset(tmp_path_factory.mktemp("what_loads") / "template", REPO)
    assert sorted(p.name for p in (root / "data/chunk-000").iterdir()) == [
        Path(D0).name,
        Path(D1).name,
    ]
    return root


@pytest.fixture
def offline(monkeypatch: pytest.MonkeyPatch) -> None:
    """A dataset LeRobot cannot read locally must fail, not fall through to the Hub."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)


def _load_everything(root: Path) -> None:
    """Every frame of the dataset through plain LeRobot, every episode through the toolkit."""
    info = json.loads((root / INFO).read_text())
    dataset = LeRobotDataset(REPO, root=root)
    assert len(dataset) == info["total_frames"]
    assert dataset.num_episodes == info["total_episodes"]
    for i in range(len(dataset)):
        assert int(dataset[i]["index"]) == i
    episodes = load_episodes(root, required=())
    assert [e["episode_index"] for e in episodes] == list(range(info["total_episodes"]))


@pytest.mark.parametrize("name", list(CORRUPTIONS))
def test_what_validates_is_what_loads(template: Path, tmp_path: Path, offline, name: str) -> None:
    corrupt, field = CORRUPTIONS[name]
    root = tmp_path / "dataset"
    shutil.copytree(template, root)
    corrupt(root)

    problems = validate_dataset(root)

    if field is None:
        assert problems == []
        _load_everything(root)
        return
    assert problems, f"{name}: validate found nothing"
    for problem in problems:
        where = problem.split(": ")[0].removesuffix(" (FABCO sidecar)")
        assert (
            where in ("data/", "meta/episodes/")
            or (template / where).is_file()
            or (root / where).is_file()
        ), f"{problem!r} names no file of the dataset"
    assert any(field in problem for problem in problems), problems
