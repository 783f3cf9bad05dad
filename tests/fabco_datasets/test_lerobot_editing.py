"""FABCO datasets edited by LeRobot's own tools (``lerobot.datasets.dataset_tools``) stay
FABCO datasets: the per-episode facts travel in the ``fabco.episode`` column, so the sidecar
the edit leaves behind is re-derived from the data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_tools import delete_episodes, merge_datasets, split_dataset

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.robot_recording import record_robot_data
from fabco_datasets.schema import EPISODE_RECORD, SIDECAR_PATH
from fabco_datasets.validation import validate_dataset
from fabco_datasets.writer import FabcoDatasetWriter
from fabco_envs import PEG_INSERTION_ID, RobotLimits

from support.dataset_factory import (
    TASK,
    demo_episode_entry,
    make_fabco_dataset,
    write_fabco_dataset,
)


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four demonstrations written by the toolkit's writer (4, 3, 5 and 6 frames)."""
    return write_fabco_dataset(tmp_path_factory.mktemp("editing") / "demos", lengths=(4, 3, 5, 6))


def _open(root: Path) -> LeRobotDataset:
    return LeRobotDataset(root.name, root=root, video_backend="pyav")


def _entries(root: Path) -> list[dict]:
    sidecar = read_sidecar(root)
    return [sidecar["episodes"][str(i)] for i in range(len(sidecar["episodes"]))]


def _states(root: Path) -> list[np.ndarray]:
    return [e["observation.state"] for e in load_episodes(root)]


def test_delete_episodes_keeps_a_valid_fabco_dataset(demos: Path, tmp_path: Path) -> None:
    out = tmp_path / "kept"
    delete_episodes(_open(demos), [1, 2], output_dir=out, repo_id="local/kept")
    assert not (out / SIDECAR_PATH).exists()  # LeRobot's tool leaves the sidecar behind
    assert validate_dataset(out) == []
    source = _entries(demos)
    assert _entries(out) == [source[0], source[3]]
    assert [e["demonstration_index"] for e in _entries(out)] == [0, 3]
    before = _states(demos)
    for got, want in zip(_states(out), [before[0], before[3]], strict=True):
        np.testing.assert_array_equal(got, want)
    sidecar = read_sidecar(out)
    assert (sidecar["kind"], sidecar["task"], sidecar["fps"]) == ("demonstrations", TASK, 20)


def test_split_then_merge_gives_back_the_episodes(demos: Path, tmp_path: Path) -> None:
    parts = split_dataset(_open(demos), {"train": [0, 2, 3], "val": [1]}, output_dir=tmp_path)
    for name, indices in (("train", [0, 2, 3]), ("val", [1])):
        assert validate_dataset(parts[name].root) == []
        assert [e["demonstration_index"] for e in _entries(parts[name].root)] == indices
    merged = tmp_path / "merged"
    merge_datasets([parts["val"], parts["train"]], "local/merged", output_dir=merged)
    assert validate_dataset(merged) == []
    assert [e["demonstration_index"] for e in _entries(merged)] == [1, 0, 2, 3]
    before = _states(demos)
    for got, want in zip(_states(merged), [before[i] for i in (1, 0, 2, 3)], strict=True):
        np.testing.assert_array_equal(got, want)


def test_robot_data_survive_delete_and_take_more_episodes(tmp_path: Path) -> None:
    """Robot data recorded in the env, cut by LeRobot, then appended to by the toolkit's
    writer: the sidecar file its commit writes holds the re-derived entries and the new one."""
    root = record_robot_data(PEG_INSERTION_ID, tmp_path / "robot", episodes=3, progress=False)
    entries = _entries(root)
    out = tmp_path / "cut"
    delete_episodes(_open(root), [0], output_dir=out, repo_id="local/cut")
    assert validate_dataset(out) == []
    assert _entries(out) == entries[1:]
    first = load_episodes(root)[0]
    frames = {k: first[k] for k in ("observation.state", "observation.environment_state", "action")}
    sidecar = read_sidecar(root)
    with FabcoDatasetWriter.open(
        out, "local/cut", "robot", task=sidecar["task"], robot_limits=sidecar["robot_limits"]
    ) as writer:
        assert writer.write_episode(frames, PEG_INSERTION_ID, entries[0]) == 2
    assert validate_dataset(out) == []
    assert json.loads((out / SIDECAR_PATH).read_text())["episodes"] == dict(
        zip(("0", "1", "2"), [*entries[1:], entries[0]], strict=True)
    )


def test_a_merge_of_different_tasks_is_not_one_fabco_dataset(demos: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    with FabcoDatasetWriter.open(
        other,
        "fabco/test-written",
        "demonstrations",
        task=TASK,
        robot_limits=RobotLimits(max_linear_speed=0.1),
    ) as writer:
        frames = {
            key: np.stack([v[key] for v in _frames_of(demos, 0)]) for key in _frames_of(demos, 0)[0]
        }
        writer.write_episode(frames, TASK, demo_episode_entry(0))
    merged = tmp_path / "merged"
    merge_datasets([_open(demos), _open(other)], "local/merged", output_dir=merged)
    problems = validate_dataset(merged)
    assert len(problems) == 1 and EPISODE_RECORD in problems[0]
    assert "robot_limits" in problems[0] and "episodes 0 and 4" in problems[0]
    with pytest.raises(ValueError, match="not one FABCO dataset"):
        read_sidecar(merged)


def _frames_of(root: Path, episode: int) -> list[dict[str, np.ndarray]]:
    """The frames of one episode of ``root`` as the writer takes them (demonstration columns)."""
    data = load_episodes(root)[episode]
    keys = (
        "observation.state",
        "observation.environment_state",
        "action",
        "feasibility",
        "feasibility.pose",
        "weight",
        "haptic.pwm",
    )
    return [{k: np.asarray(data[k][t]) for k in keys} for t in range(len(data["frame_index"]))]


def test_a_sidecar_file_of_another_rate_than_the_data_is_reported(
    demos: Path, tmp_path: Path
) -> None:
    root = tmp_path / "edited"
    delete_episodes(_open(demos), [0], output_dir=root, repo_id="local/edited")
    sidecar = read_sidecar(root)
    sidecar["fps"] = 30
    (root / SIDECAR_PATH).write_text(json.dumps(sidecar))
    problems = validate_dataset(root)
    assert f"{SIDECAR_PATH}: fps differs from the {EPISODE_RECORD} records in the data" in problems


def test_a_dataset_from_before_the_records_needs_its_sidecar(tmp_path: Path) -> None:
    """Datasets written without the ``fabco.episode`` column keep loading with their sidecar
    file; LeRobot's tools cannot carry what is only in that file."""
    root = make_fabco_dataset(tmp_path / "old", lengths=(5, 6, 7))
    assert validate_dataset(root) == []
    out = tmp_path / "cut"
    delete_episodes(_open(root), [1], output_dir=out, repo_id="local/cut")
    assert validate_dataset(out) == [f"{SIDECAR_PATH} (FABCO sidecar): missing"]
