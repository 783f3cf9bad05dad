"""Shared pytest set-up: headless rendering and the envs registered."""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
# Keep lerobot's and datasets' caches of this test run out of the user's home.
os.environ.setdefault("HF_HOME", tempfile.mkdtemp(prefix="fabco-tests-hf-"))

import pytest  # noqa: E402

import fabco_envs  # noqa: E402,F401  (registers the env ids)
from fabco_dynamics.training import TrainingResult, train_dynamics  # noqa: E402
from fabco_envs.robot_episodes import RobotEpisode, robot_data_episodes  # noqa: E402

SMALL_DYNAMICS = {"episodes": 100, "epochs": 40}
"""Robot references and epochs of the small-scale dynamics models the tests share
(``python train.py dynamics`` defaults: 200 and 100)."""


def _small_dynamics(task: str) -> tuple[TrainingResult, list[RobotEpisode]]:
    episodes = list(robot_data_episodes(task, SMALL_DYNAMICS["episodes"], seed=1))
    result = train_dynamics(episodes, task, epochs=SMALL_DYNAMICS["epochs"], seed=0, progress=False)
    return result, episodes


@pytest.fixture(scope="session")
def peg_dynamics() -> tuple[TrainingResult, list[RobotEpisode]]:
    """Small-scale dynamics models of the peg task (trained once per test run) and its data."""
    return _small_dynamics("fabco/PegInsertion-v0")


@pytest.fixture(scope="session")
def circle_dynamics() -> tuple[TrainingResult, list[RobotEpisode]]:
    """Small-scale dynamics models of the circle task and its data."""
    return _small_dynamics("fabco/CircleTracing-v0")


@pytest.fixture(scope="session")
def peg_dynamics_dir(peg_dynamics, tmp_path_factory) -> str:
    """The peg models saved with save_pretrained (a folder to pass as ``dynamics``)."""
    path = tmp_path_factory.mktemp("peg_dynamics")
    peg_dynamics[0].models.save_pretrained(path)
    return str(path)


@pytest.fixture(scope="session")
def circle_dynamics_dir(circle_dynamics, tmp_path_factory) -> str:
    """The circle models saved with save_pretrained."""
    path = tmp_path_factory.mktemp("circle_dynamics")
    circle_dynamics[0].models.save_pretrained(path)
    return str(path)
