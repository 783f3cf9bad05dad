"""Robot data for the dynamics models: the robot tracking random reference trajectories.

Each episode is one random reference (:func:`fabco_envs.random_reference`) tracked by
:class:`fabco_envs.TrackingPolicy` in the task's robot env, with obstacles out of collision
(the robot's dynamics do not depend on the scene; the table stays). Frame ``t`` holds the
pose observed before the action and the action commanded at ``t``, so
``poses[t + 1]`` is the result of ``actions[t]``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import task_spec
from fabco_envs.tracking import TrackingPolicy, random_reference

SETTLE_STEPS = 10
"""Steps recorded after a reference ends, so the data show the robot coming to rest."""


@dataclass(frozen=True)
class TrackedEpisode:
    """One tracked reference: ``poses`` (T, 6) in m/rad and ``actions`` (T, 6) in m/s, rad/s.

    The last frame's action is the command issued at the last step (its result is not
    recorded).
    """

    poses: np.ndarray
    actions: np.ndarray


def make_robot_env(env_id: str, robot_limits: RobotLimits | None = None) -> gym.Env:
    """The task's robot env set up for recording robot data (no obstacles, no time limit)."""
    kwargs: dict = {"max_episode_steps": None, "reset_noise_scale": 0.0}
    kwargs.update(task_spec(env_id).robot_data_kwargs)
    if robot_limits is not None:
        kwargs["robot_limits"] = robot_limits
    return gym.make(env_id, **kwargs)


def track_episode(env: gym.Env, rng: np.random.Generator) -> TrackedEpisode:
    """Track one random reference from a random start pose; return the recorded episode."""
    base = env.unwrapped
    reference = random_reference(
        base.workspace_low, base.workspace_high, rng, limits=base.robot_limits
    )
    start = reference.waypoints[0].copy()
    start[:3] = np.clip(start[:3], base.reach[0], base.reach[1])
    start[3:] = reference.pose(0.0)[3:]
    obs, _ = env.reset(seed=int(rng.integers(2**31)), options={"initial_pose": start})
    policy = TrackingPolicy(reference, dt=base.dt)
    poses, actions = [], []
    steps = int(np.ceil(reference.duration / base.dt)) + SETTLE_STEPS
    for _ in range(steps):
        pose = np.asarray(obs, dtype=float)
        action = np.clip(policy(pose), env.action_space.low, env.action_space.high)
        poses.append(pose)
        actions.append(action)
        obs, *_ = env.step(action.astype(np.float32))
    return TrackedEpisode(np.array(poses), np.array(actions))


def episode_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of episode ``index`` of a recording seeded ``seed``: each episode can be
    reproduced (or a recording resumed) on its own."""
    return np.random.default_rng([seed, index])


def robot_data_episodes(
    env_id: str,
    episodes: int,
    seed: int,
    robot_limits: RobotLimits | None = None,
    start: int = 0,
) -> Iterator[TrackedEpisode]:
    """Episodes ``start .. episodes - 1`` tracked in ``env_id``, episode ``i`` drawn from
    :func:`episode_rng` ``(seed, i)``; same seed, same data."""
    env = make_robot_env(env_id, robot_limits)
    try:
        for index in range(start, episodes):
            yield track_episode(env, episode_rng(seed, index))
    finally:
        env.close()
