"""record_robot_data: a small recording, bitwise reproducible, with progress, resumable."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.robot_recording import record_robot_data
from fabco_datasets.schema import SIDECAR_PATH
from fabco_datasets.validation import validate_dataset
from fabco_envs import CIRCLE_TRACING_ARM_ID, CIRCLE_TRACING_ID, RENAMED_TASK_IDS, CircleTracingEnv
from fabco_pipelines.workflows import robot_episodes

from support.files import file_hashes

EPISODES = 3


def contents(root: Path) -> tuple[dict, list[dict[str, bytes]]]:
    """What a reader gets: the sidecar and every episode's columns (as bytes)."""
    episodes = [{k: np.asarray(v).tobytes() for k, v in e.items()} for e in load_episodes(root)]
    return read_sidecar(root), episodes


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("robot") / "circle"
    return record_robot_data(CIRCLE_TRACING_ID, root, episodes=EPISODES, seed=7, progress=False)


def test_recording_is_a_fabco_robot_dataset(recorded: Path) -> None:
    assert validate_dataset(recorded) == []
    sidecar = read_sidecar(recorded)
    assert (sidecar["kind"], sidecar["task"], sidecar["fps"]) == ("robot", CIRCLE_TRACING_ID, 20)
    assert sidecar["episodes"] == {
        str(i): {"reference": "random spline", "seed": [7, i]} for i in range(EPISODES)
    }
    dataset = LeRobotDataset("circle", root=recorded)
    assert dataset.meta.total_episodes == EPISODES
    assert dataset.meta.tasks.index.tolist() == ["track random reference"]
    episodes = load_episodes(recorded)
    assert len(episodes) == EPISODES
    for episode in episodes:
        np.testing.assert_array_equal(
            episode["observation.environment_state"],
            np.broadcast_to(
                CircleTracingEnv.target.astype(np.float32), (len(episode["action"]), 3)
            ),
        )
        # the robot moves, and was commanded to
        assert np.ptp(episode["observation.state"][:, :3], axis=0).max() > 0.01
        assert np.abs(episode["action"]).max() > 0


def test_same_seed_same_bits_and_progress(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    again = record_robot_data(CIRCLE_TRACING_ID, tmp_path / "circle", episodes=EPISODES, seed=7)
    assert f"{EPISODES}/{EPISODES}" in capsys.readouterr().err
    assert file_hashes(again) == file_hashes(recorded)


def test_a_resumed_recording_equals_an_uninterrupted_one(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "circle"
    record_robot_data(CIRCLE_TRACING_ID, root, episodes=1, seed=7, progress=False)
    record_robot_data(CIRCLE_TRACING_ID, root, episodes=EPISODES, seed=7, progress=False)
    assert capsys.readouterr().err == ""
    # The same data, bit for bit (the files differ where the commits fell: episodes are
    # committed in batches of COMMIT_EVERY).
    assert contents(root) == contents(recorded)
    again = file_hashes(root)
    record_robot_data(CIRCLE_TRACING_ID, root, episodes=EPISODES, seed=7, progress=False)
    assert file_hashes(root) == again


def test_another_seed_differs_and_cannot_resume(recorded: Path, tmp_path: Path) -> None:
    other = record_robot_data(CIRCLE_TRACING_ID, tmp_path / "c", episodes=1, seed=8, progress=False)
    first = load_episodes(recorded)[0]["observation.state"]
    assert not np.array_equal(load_episodes(other)[0]["observation.state"][:10], first[:10])
    with pytest.raises(ValueError, match=r"episodes \['0'\] were not recorded with seed 7"):
        record_robot_data(CIRCLE_TRACING_ID, other, episodes=2, seed=7, progress=False)


def test_a_dataset_of_an_old_task_id_loads_and_resumes_as_the_renamed_task(
    tmp_path: Path,
) -> None:
    old, new = "fabco/CircleTracing-v1", CIRCLE_TRACING_ARM_ID
    assert RENAMED_TASK_IDS[old] == new
    root = record_robot_data(new, tmp_path / "arm", episodes=1, seed=7, progress=False)
    # What a release before the rename wrote: the same recording, its sidecar naming the old id.
    sidecar_path = root / SIDECAR_PATH
    sidecar_path.write_text(json.dumps(json.loads(sidecar_path.read_text()) | {"task": old}))

    for read in (validate_dataset, read_sidecar, lambda r: robot_episodes(r, new)):
        with pytest.warns(FutureWarning, match=f"{old}.*{new}"):
            read(root)
    with pytest.warns(FutureWarning):
        assert validate_dataset(root) == [] and read_sidecar(root)["task"] == new
        assert len(robot_episodes(root, new)) == 1
        # Recording on into it appends, and the sidecar written then names the new id.
        record_robot_data(new, root, episodes=2, seed=7, progress=False)
    assert json.loads(sidecar_path.read_text())["task"] == new
    assert len(load_episodes(root)) == 2
