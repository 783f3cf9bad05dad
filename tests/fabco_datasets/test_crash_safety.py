"""A recording process killed with SIGKILL leaves its committed episodes loadable and resumable.

Real subprocesses, real SIGKILL: one killed at a random moment of ``record_robot_data``, and
six killed at each step of an episode's commit (see ``fabco_datasets.writer``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from fabco_datasets.episodes import load_episodes
from fabco_datasets.robot_recording import COMMIT_EVERY, record_robot_data
from fabco_datasets.schema import SIDECAR_PATH
from fabco_datasets.validation import validate_dataset
from fabco_datasets.writer import STAGING_DIR, FabcoDatasetWriter
from fabco_envs import CIRCLE_TRACING_ID, RobotLimits

from support.files import file_hashes

pytestmark = pytest.mark.slow

ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
REPO_ID = "fabco/crash"
LIMITS = RobotLimits().to_dict()
START_TIMEOUT_S = 120


def _sidecar_episodes(root: Path) -> int:
    try:
        return len(json.loads((root / SIDECAR_PATH).read_text())["episodes"])
    except (FileNotFoundError, json.JSONDecodeError):
        return 0


def _info_episodes(root: Path) -> int:
    return json.loads((root / "meta/info.json").read_text())["total_episodes"]


def test_sigkill_during_recording_keeps_episodes_and_resumes(tmp_path: Path) -> None:
    root = tmp_path / "robot"
    code = (
        "from fabco_datasets.robot_recording import record_robot_data\n"
        f"record_robot_data({CIRCLE_TRACING_ID!r}, {str(root)!r}, episodes=200, seed=3,"
        f" repo_id={REPO_ID!r}, progress=False)\n"
    )
    process = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, env=ENV)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        # Killed once a first batch is committed (robot data commits COMMIT_EVERY episodes
        # at a time), at whatever step of a later one the recording then is.
        while not (root / "meta/info.json").is_file() or _info_episodes(root) < 1:
            assert process.poll() is None, "the recording ended before it was killed"
            assert time.monotonic() < deadline, "the recording did not start"
            time.sleep(0.02)
        process.send_signal(signal.SIGKILL)
        assert process.wait(timeout=30) == -signal.SIGKILL
    finally:
        process.kill()

    committed = _info_episodes(root)
    # The sidecar is committed just before info.json: at most one batch ahead (its extra
    # entries are dropped when a writer next opens the dataset).
    assert committed <= _sidecar_episodes(root) <= committed + COMMIT_EVERY
    assert committed >= 1
    dataset = LeRobotDataset(REPO_ID, root=root)
    assert dataset.meta.total_episodes == committed
    assert int(dataset[len(dataset) - 1]["episode_index"]) == committed - 1
    assert [e["episode_index"] for e in load_episodes(root)] == list(range(committed))

    total = committed + 2
    record_robot_data(CIRCLE_TRACING_ID, root, episodes=total, seed=3, progress=False)
    assert not (root / STAGING_DIR).exists()
    assert validate_dataset(root) == []
    assert LeRobotDataset(REPO_ID, root=root).meta.total_episodes == total
    fresh = record_robot_data(
        CIRCLE_TRACING_ID, tmp_path / "fresh", episodes=total, seed=3, progress=False
    )
    assert file_hashes(root, "data/*/*.parquet") == file_hashes(fresh, "data/*/*.parquet")


def _frames(length: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    # A slow random walk from 50 mm above the circle's centre: plausible robot data, which
    # validate_dataset checks (inside the reachable box, human-possible speeds).
    state = np.cumsum(rng.normal(0, 0.002, (length, 6)), axis=0) + [0, 0, 0.05, 0, 0, 0]
    return {
        "observation.state": state.astype(np.float32),
        "observation.environment_state": np.zeros((length, 3), np.float32),
        "action": rng.normal(0, 0.05, (length, 6)).astype(np.float32),
    }


KILL_SCRIPT = """
import os, signal, sys
import numpy as np
from lerobot.datasets import LeRobotDataset
from fabco_datasets.writer import FabcoDatasetWriter

root, point = sys.argv[1], sys.argv[2]

def frames(length, seed):
    rng = np.random.default_rng(seed)
    # A slow random walk from 50 mm above the circle's centre: plausible robot data, which
    # validate_dataset checks (inside the reachable box, human-possible speeds).
    state = np.cumsum(rng.normal(0, 0.002, (length, 6)), axis=0) + [0, 0, 0.05, 0, 0, 0]
    return {
        "observation.state": state.astype(np.float32),
        "observation.environment_state": np.zeros((length, 3), np.float32),
        "action": rng.normal(0, 0.05, (length, 6)).astype(np.float32),
    }

def die():
    os.kill(os.getpid(), signal.SIGKILL)

writer = FabcoDatasetWriter.open(
    root, "fabco/crash", "robot", task="fabco/CircleTracing-v0", robot_limits=LIMITS
)
for index in range(2):
    writer.write_episode(frames(8 + index, index), "track", {"seed": index})
if point == "finalize":
    LeRobotDataset.finalize = lambda self: die()
else:
    real_replace, calls = os.replace, []
    def replace(src, dst):
        real_replace(src, dst)
        calls.append(dst)
        if len(calls) == int(point):
            die()
    os.replace = replace
writer.write_episode(frames(10, 2), "track", {"seed": 2})
"""

KILL_POINTS = {
    # kill point: episodes a plain LeRobotDataset sees right after the kill, and after the
    # writer reopened the folder (rolled the journal forward, or dropped the staging)
    "finalize": (2, 2),  # inside lerobot's write of the staged episode: footerless parquet
    "1": (2, 2),  # staged sidecar written, no journal yet
    "2": (2, 3),  # journal written, nothing moved
    "3": (2, 3),  # data file moved into the dataset
    "7": (2, 3),  # data, episodes, tasks, stats and sidecar moved; info.json not
    "8": (3, 3),  # info.json moved (committed), staging not yet removed
}


def test_sigkill_at_each_commit_step(tmp_path: Path) -> None:
    script = f"LIMITS = {LIMITS!r}\n" + textwrap.dedent(KILL_SCRIPT)
    roots = {point: tmp_path / f"kill-{point}" for point in KILL_POINTS}
    processes = {
        point: subprocess.Popen(
            [sys.executable, "-c", script, str(root), point], cwd=tmp_path, env=ENV
        )
        for point, root in roots.items()
    }
    try:
        codes = {point: p.wait(timeout=300) for point, p in processes.items()}
    finally:
        for p in processes.values():
            p.kill()
    assert codes == dict.fromkeys(KILL_POINTS, -signal.SIGKILL)

    for point, (after_kill, after_reopen) in KILL_POINTS.items():
        root = roots[point]
        assert (root / STAGING_DIR).exists(), point
        dataset = LeRobotDataset(REPO_ID, root=root)
        assert dataset.meta.total_episodes == after_kill, point
        if point == "3":
            assert len(list(root.glob("data/*/*.parquet"))) == 3
            assert len(list(root.glob("meta/episodes/*/*.parquet"))) == 2
        if point == "7":
            assert _sidecar_episodes(root) == 3
        assert len(dataset) == sum(8 + i for i in range(after_kill)), point
        with FabcoDatasetWriter.open(
            root, REPO_ID, "robot", task=CIRCLE_TRACING_ID, robot_limits=LIMITS
        ) as writer:
            assert writer.num_episodes == after_reopen, point
            assert not (root / STAGING_DIR).exists(), point
            writer.write_episode(_frames(5, 9), "track", {"seed": 9})
        assert validate_dataset(root) == [], point
        episodes = load_episodes(root)
        assert [len(e["action"]) for e in episodes] == [8, 9, 10][:after_reopen] + [5], point
        np.testing.assert_array_equal(episodes[-1]["action"], _frames(5, 9)["action"])
        if after_reopen == 3:
            np.testing.assert_array_equal(episodes[2]["action"], _frames(10, 2)["action"])
