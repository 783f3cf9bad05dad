"""Record robot data (the robot tracking random references) into a LeRobot dataset.

Episode ``i`` of a recording with seed ``s`` is :func:`fabco_envs.robot_episodes.track_episode`
with its own generator :func:`fabco_envs.robot_episodes.episode_rng` ``(s, i)``, so every episode
is reproducible on its own: an interrupted recording resumed with the same arguments gives the
same data, bit for bit, as an uninterrupted one (and the same as
``fabco_envs.robot_episodes.robot_data_episodes``). Its sidecar entry is
``{"reference": "random spline", "seed": [s, i]}``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from fabco_datasets.episodes import read_sidecar
from fabco_datasets.writer import FabcoDatasetWriter
from fabco_envs.robot import RobotLimits
from fabco_envs.robot_episodes import RobotDataConfig, episode_rng, make_robot_env, track_episode
from fabco_envs.tasks import TaskSpec, task_spec

TASK_TEXT = "track random reference"
"""LeRobot task string of robot-data episodes."""
COMMIT_EVERY = 10
"""Episodes per commit of the writer: a commit costs about what one episode's tracking does,
so committing one by one would spend much of a recording writing; a crash loses at most the
uncommitted episodes, and resuming records them again, bit for bit."""


def record_robot_data(
    env_id: TaskSpec | str,
    root: str | Path,
    episodes: int = RobotDataConfig.episodes,
    seed: int = RobotDataConfig.seed,
    repo_id: str | None = None,
    robot_limits: RobotLimits | None = None,
    progress: bool = True,
) -> Path:
    """Record ``episodes`` tracked random references of ``env_id`` at ``root``; returns ``root``.

    Features: ``observation.state`` = pose (m, rad), ``observation.environment_state`` = the
    task's target (m), ``action`` = commanded twist (m/s, rad/s); one episode per reference, at
    the env's control rate. If ``root`` already holds robot data of the same env, limits and
    seed, the episodes there are kept and recording continues with the next episode index up
    to ``episodes`` in total. ``repo_id`` defaults to the folder name; ``robot_limits`` to
    ``RobotLimits()``. ``progress`` shows a tqdm bar (stderr).
    """
    root = Path(root)
    spec = task_spec(env_id)
    limits = robot_limits if robot_limits is not None else RobotLimits()
    env = make_robot_env(spec, limits)
    try:
        dt = env.unwrapped.dt
        fps = round(1.0 / dt)
        if not np.isclose(fps * dt, 1.0):
            raise ValueError(f"{spec.env_id}: control period {dt} s is not 1/integer")
        target = np.asarray(spec.env_class.target, dtype=np.float32)
        with FabcoDatasetWriter.open(
            root, repo_id or root.name, "robot", task=spec.env_id, robot_limits=limits, fps=fps
        ) as writer:
            start = writer.num_episodes
            recorded = read_sidecar(root)["episodes"]
            if other := [k for k, e in recorded.items() if e.get("seed") != [seed, int(k)]]:
                raise ValueError(
                    f"{root}: episodes {other} were not recorded with seed {seed}; resume with "
                    "the seed they were recorded with, or record into another folder"
                )
            bar = tqdm(
                range(start, episodes),
                initial=start,
                total=episodes,
                disable=not progress,
                desc=f"robot data {spec.env_id}",
                unit="episode",
            )
            batch = []
            for index in bar:
                episode = track_episode(env, episode_rng(seed, index))
                length = len(episode.poses)
                frames = {
                    "observation.state": episode.poses,
                    "observation.environment_state": np.broadcast_to(target, (length, 3)),
                    "action": episode.actions,
                }
                batch.append(
                    (frames, TASK_TEXT, {"reference": "random spline", "seed": [seed, index]})
                )
                if len(batch) == COMMIT_EVERY or index == episodes - 1:
                    writer.write_episodes(batch)
                    batch = []
    finally:
        env.close()
    return root
