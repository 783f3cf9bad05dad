"""FabcoDatasetWriter: create, resume, refusals, bad episodes, sidecar, plain-lerobot loading."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.schema import SIDECAR_PATH
from fabco_datasets.validation import validate_dataset
from fabco_datasets.writer import JOURNAL, STAGING_DIR, FabcoDatasetWriter
from fabco_envs import PEG_INSERTION_ID, PegInsertionEnv, RobotLimits
from fabco_feasibility.scores import haptic_pwm, training_weights

from support.dataset_factory import make_fabco_dataset, make_plain_dataset
from support.files import file_hashes

TASK = PEG_INSERTION_ID
LIMITS = RobotLimits().to_dict()


def demo_frames(length: int, seed: int = 0) -> dict[str, np.ndarray]:
    """One demonstration episode of ``length`` frames: a smooth path in the peg workspace (m,
    rad), the task's target, and labels that agree (f_t = min f_td; κ, γ, τ of demo_meta)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, length)[:, None]
    start, goal = rng.uniform(
        [-0.2, -0.1, 0.02, -0.2, -0.2, -0.2], [0.2, 0.1, 0.2, 0.2, 0.2, 0.2], (2, 6)
    )
    pose_f = rng.uniform(0.5, 1.0, (length, 6)).astype(np.float32)
    f = pose_f.min(axis=1)
    return {
        "observation.state": (start + (goal - start) * t).astype(np.float32),
        "observation.environment_state": np.tile(PegInsertionEnv.target, (length, 1)),
        "action": rng.normal(0, 0.1, (length, 6)),
        "feasibility": f,
        "feasibility.pose": pose_f,
        "weight": training_weights(f, 0.7, 10).astype(np.float32)[:, None],
        "haptic.pwm": haptic_pwm(f, 0.7),
    }


def demo_meta(index: int) -> dict:
    return {
        "condition": "visual",
        "subject": 0,
        "demonstrator": "sim-0",
        "demonstration_index": index,
        "sigma_f": [0.005] * 3 + [0.05] * 3,
        "kappa": 0.7,
        "gamma": 10,
        "tau": 0.7,
        "aggregation": "min",
        "dynamics": "fabco/test-dynamics",
    }


def open_demos(root: Path, **overrides: object) -> FabcoDatasetWriter:
    kwargs: dict = {"task": TASK, "robot_limits": LIMITS, "fps": 20} | overrides
    kind = kwargs.pop("kind", "demonstrations")
    return FabcoDatasetWriter.open(root, "fabco/test-demos", kind, **kwargs)


@pytest.fixture(scope="module")
def two_episodes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A demonstration dataset written in two sessions (create, then resume): 5 + 7 frames."""
    root = tmp_path_factory.mktemp("writer") / "demos"
    with open_demos(root) as writer:
        assert writer.write_episode(demo_frames(5, 0), "insert the peg", demo_meta(0)) == 0
    with open_demos(root) as writer:
        assert writer.num_episodes == 1
        assert writer.write_episode(demo_frames(7, 1), "insert the peg", demo_meta(1)) == 1
    return root


def test_create_and_resume_load_with_plain_lerobot(two_episodes: Path) -> None:
    dataset = LeRobotDataset("fabco/test-demos", root=two_episodes)
    assert dataset.meta.total_episodes == 2
    assert len(dataset) == 12
    expected = demo_frames(7, 1)
    item = dataset[5 + 3]
    assert int(item["episode_index"]) == 1
    np.testing.assert_array_equal(
        item["observation.state"].numpy(), expected["observation.state"][3]
    )
    assert float(item["feasibility"]) == pytest.approx(float(expected["feasibility"][3]))
    assert dataset.meta.tasks.index.tolist() == ["insert the peg"]
    assert validate_dataset(two_episodes) == []


def test_sidecar_matches_the_episodes(two_episodes: Path) -> None:
    sidecar = read_sidecar(two_episodes)
    assert sidecar == {
        "format_version": 1,
        "kind": "demonstrations",
        "task": TASK,
        "fps": 20,
        "robot_limits": LIMITS,
        "episodes": {"0": demo_meta(0), "1": demo_meta(1)},
    }
    assert not (two_episodes / STAGING_DIR).exists()


def test_load_episodes_returns_numpy_per_episode(two_episodes: Path) -> None:
    episodes = load_episodes(two_episodes, required=("observation.state", "action", "weight"))
    assert [e["episode_index"] for e in episodes] == [0, 1]
    for episode, length, seed in zip(episodes, (5, 7), (0, 1), strict=True):
        frames = demo_frames(length, seed)
        assert episode["observation.state"].shape == (length, 6)
        assert episode["feasibility"].shape == (length,)
        assert episode["weight"].shape == (length,)
        np.testing.assert_array_equal(episode["frame_index"], np.arange(length))
        for key, values in frames.items():
            expected = np.asarray(values, np.float32).reshape(length, -1)
            np.testing.assert_array_equal(episode[key].reshape(length, -1), expected)


def test_load_episodes_names_missing_label_columns(tmp_path: Path) -> None:
    root = make_plain_dataset(tmp_path / "plain")
    with pytest.raises(ValueError, match=r"feasibility, weight.*fabco-dataset record"):
        load_episodes(root, required=("observation.state", "feasibility", "weight"))
    assert len(load_episodes(root)) == 1


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"fps": 30}, r"fps: dataset has 20, asked for 30"),
        ({"task": "fabco/CircleTracing-v0"}, r"task: dataset has 'fabco/PegInsertion-v0'"),
        ({"kind": "robot"}, r"kind: dataset has 'demonstrations'.*extra features: feasibility"),
        ({"robot_limits": {**LIMITS, "max_linear_speed": 0.5}}, r"robot_limits"),
    ],
)
def test_a_different_dataset_is_refused_and_untouched(
    two_episodes: Path, overrides: dict, message: str
) -> None:
    before = file_hashes(two_episodes)
    with pytest.raises(ValueError, match=message):
        open_demos(two_episodes, **overrides)
    assert file_hashes(two_episodes) == before


def test_another_schema_or_a_foreign_folder_is_refused(tmp_path: Path) -> None:
    plain = make_plain_dataset(tmp_path / "plain")
    with pytest.raises(ValueError, match=r"not a FABCO one"):
        open_demos(plain)
    robot = make_fabco_dataset(tmp_path / "robot", kind="robot")
    sidecar = json.loads((robot / SIDECAR_PATH).read_text())
    (robot / SIDECAR_PATH).write_text(json.dumps(sidecar | {"robot_limits": LIMITS}))
    before = file_hashes(robot)
    with pytest.raises(ValueError, match=r"features missing: feasibility, feasibility.pose"):
        open_demos(robot)
    assert file_hashes(robot) == before
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("not a dataset")
    with pytest.raises(ValueError, match=r"not a LeRobot dataset"):
        open_demos(other)
    assert [p.name for p in other.iterdir()] == ["notes.txt"]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda f: f.pop("weight"), r"lacks features: weight"),
        (lambda f: f.update(extra=np.zeros(5)), r"not in the demonstrations schema: extra"),
        (lambda f: f.update(action=np.zeros((5, 5))), r"action: shape \(5, 5\)"),
        (lambda f: f.update(feasibility=np.ones(4)), r"different numbers of frames"),
        (lambda f: f["observation.state"].__setitem__((4, 2), np.nan), r"non-finite.*frame 4"),
        (lambda f: f.update(action=np.full((5, 6), 1e39)), r"action: non-finite"),
        (lambda f: f.update(weight=np.full(5, 0.5)), r"weight: values must be 0 or 1"),
        (lambda f: f.update({"haptic.pwm": np.full(5, 1.5)}), r"haptic.pwm: .*\[0, 1\]"),
        (lambda f: f.update({k: v[:1] for k, v in f.items()}), r"1 frame\(s\); at least 2"),
    ],
)
def test_a_bad_episode_writes_nothing(two_episodes: Path, edit, message: str) -> None:
    frames = demo_frames(5, 2)
    edit(frames)
    before = file_hashes(two_episodes)
    with open_demos(two_episodes) as writer, pytest.raises(ValueError, match=message):
        writer.write_episode(frames, "insert the peg", demo_meta(2))
    assert file_hashes(two_episodes) == before


def test_a_batch_is_written_whole_or_not_at_all(two_episodes: Path, tmp_path: Path) -> None:
    root = shutil.copytree(two_episodes, tmp_path / "demos")
    bad = demo_frames(5, 3)
    bad["weight"] = np.full(5, 0.5)
    before = file_hashes(root)
    batch = [(demo_frames(6, 2), "insert the peg", demo_meta(2)), (bad, "insert", demo_meta(3))]
    with open_demos(root) as writer, pytest.raises(ValueError, match="weight"):
        writer.write_episodes(batch)
    assert file_hashes(root) == before
    batch[1] = (demo_frames(4, 3), "insert the peg", demo_meta(3))
    with open_demos(root) as writer:
        assert writer.write_episodes(batch) == [2, 3]
    assert validate_dataset(root) == []
    episodes = load_episodes(root)
    assert [len(e["action"]) for e in episodes] == [5, 7, 6, 4]
    np.testing.assert_array_equal(
        episodes[3]["action"], demo_frames(4, 3)["action"].astype(np.float32)
    )
    assert LeRobotDataset("fabco/test-demos", root=root).meta.total_episodes == 4


@pytest.mark.parametrize(
    ("task_text", "meta", "message"),
    [
        ("", demo_meta(2), r"task_text"),
        ("insert", {**demo_meta(2), "kappa": float("nan")}, r"not JSON-serialisable"),
        ("insert", {**demo_meta(2), "dynamics": object()}, r"not JSON-serialisable"),
        ("insert", {"condition": "visual"}, r"lacks: subject, demonstration_index"),
    ],
)
def test_bad_episode_meta_writes_nothing(
    two_episodes: Path, task_text: str, meta: dict, message: str
) -> None:
    before = file_hashes(two_episodes)
    with open_demos(two_episodes) as writer, pytest.raises(ValueError, match=message):
        writer.write_episode(demo_frames(5, 2), task_text, meta)
    assert file_hashes(two_episodes) == before


def test_one_writer_at_a_time(tmp_path: Path) -> None:
    with open_demos(tmp_path / "demos"), pytest.raises(RuntimeError, match="another"):
        open_demos(tmp_path / "demos")
    with open_demos(tmp_path / "demos") as writer:
        writer.close()
        with pytest.raises(RuntimeError, match="closed"):
            writer.write_episode(demo_frames(5), "insert", demo_meta(0))


def test_an_uncommitted_staging_is_discarded(two_episodes: Path, tmp_path: Path) -> None:
    root = shutil.copytree(two_episodes, tmp_path / "demos")
    staging = root / STAGING_DIR / "data" / "chunk-000"
    staging.mkdir(parents=True)
    (staging / "file-002.parquet").write_bytes(b"PAR1 half written")
    with open_demos(root) as writer:
        assert not (root / STAGING_DIR).exists()
        assert writer.num_episodes == 2
        assert writer.write_episode(demo_frames(6, 3), "insert the peg", demo_meta(2)) == 2
    assert validate_dataset(root) == []
    assert not list(root.rglob(JOURNAL))


def test_sidecar_entries_of_absent_episodes_are_dropped(two_episodes: Path, tmp_path: Path) -> None:
    root = shutil.copytree(two_episodes, tmp_path / "demos")
    sidecar = read_sidecar(root)
    sidecar["episodes"]["2"] = demo_meta(2)
    (root / SIDECAR_PATH).write_text(json.dumps(sidecar))
    with open_demos(root):
        pass
    assert sorted(read_sidecar(root)["episodes"]) == ["0", "1"]
    del sidecar["episodes"]["1"], sidecar["episodes"]["2"]
    (root / SIDECAR_PATH).write_text(json.dumps(sidecar))
    with pytest.raises(ValueError, match=r"episodes \[1\] have no entry"):
        open_demos(root)


def test_an_empty_folder_becomes_a_dataset(tmp_path: Path) -> None:
    root = tmp_path / "demos"
    root.mkdir()
    with open_demos(root) as writer:
        assert writer.num_episodes == 0
        assert writer.write_episode(demo_frames(4), "insert the peg", demo_meta(0)) == 0
    assert LeRobotDataset("fabco/test-demos", root=root).meta.total_episodes == 1
    assert not [p for p in tmp_path.iterdir() if p.name != "demos"]


def test_a_commit_is_fsynced_in_journal_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Power loss: staged files and the journal reach the disk before any commit rename, and
    each rename's folder is flushed before the next rename (``info.json``, the commit point,
    last)."""
    root = (tmp_path / "demos").resolve()
    writer = open_demos(root)
    events: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        real_fsync(fd)

    def replace(src: str | Path, dst: str | Path) -> None:
        real_replace(src, dst)
        events.append(("replace", str(dst)))

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    with writer:
        writer.write_episode(demo_frames(5), "insert the peg", demo_meta(0))

    staging = root / STAGING_DIR
    journal_at = events.index(("replace", str(staging / JOURNAL)))
    assert any(  # the journal's temporary file, before its rename
        kind == "fsync" and Path(path).name.startswith(f".{JOURNAL}.")
        for kind, path in events[:journal_at]
    )
    commits = [i for i, (kind, _) in enumerate(events) if kind == "replace" and i > journal_at]
    assert Path(events[commits[-1]][1]) == root / "meta/info.json"
    before_journal = {path for kind, path in events[:journal_at] if kind == "fsync"}
    for n, i in enumerate(commits):
        target = Path(events[i][1])
        rel = target.relative_to(root)
        assert str(staging / rel) in before_journal, rel
        until = commits[n + 1] if n + 1 < len(commits) else len(events)
        assert ("fsync", str(target.parent)) in events[i + 1 : until], rel
    assert validate_dataset(root) == []


def test_the_data_files_are_those_plain_lerobot_writes(tmp_path: Path) -> None:
    """The writer lets lerobot skip its per-frame image embedding (FABCO schemas hold no
    images); what it writes is what plain lerobot writes for the same frames, but for the
    ``datasets`` fingerprint lerobot's embedding step adds to the schema's metadata (a random
    one, different in every plain-lerobot run)."""
    import pyarrow.parquet as pq

    from fabco_datasets.episode_records import episode_record
    from fabco_datasets.schema import DEMO_FEATURES, EPISODE_RECORD, EPISODE_RECORD_FEATURE
    from fabco_datasets.writer import _check_frames

    episodes = [demo_frames(30, seed) for seed in range(3)]
    with open_demos(tmp_path / "fabco") as writer:
        writer.write_episodes([(e, "insert the peg", demo_meta(i)) for i, e in enumerate(episodes)])
    sidecar = read_sidecar(tmp_path / "fabco")
    dataset_fields = {k: v for k, v in sidecar.items() if k != "episodes"}
    features = {**DEMO_FEATURES, EPISODE_RECORD: EPISODE_RECORD_FEATURE}
    plain = LeRobotDataset.create(
        "fabco/test-demos", fps=20, features=features, root=tmp_path / "plain",
        robot_type="fabco_sim", use_videos=False,
    )  # fmt: skip
    for i, frames in enumerate(episodes):
        arrays = _check_frames(frames, DEMO_FEATURES, "demonstrations")
        record = episode_record(dataset_fields, sidecar["episodes"][str(i)])
        for t in range(30):
            plain.add_frame(
                {k: v[t] for k, v in arrays.items()}
                | {EPISODE_RECORD: record, "task": "insert the peg"}
            )
        plain.save_episode()
    plain.finalize()
    ours = sorted((tmp_path / "fabco" / "data").glob("*/*.parquet"))
    theirs = sorted((tmp_path / "plain" / "data").glob("*/*.parquet"))
    assert len(ours) == len(theirs) == 1
    table, expected = pq.read_table(ours[0]), pq.read_table(theirs[0])
    assert table.equals(expected)
    ours_meta, theirs_meta = (
        json.loads(t.schema.metadata[b"huggingface"]) for t in (table, expected)
    )
    theirs_meta.pop("fingerprint")
    assert ours_meta == theirs_meta
