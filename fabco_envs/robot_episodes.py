"""Robot data for the dynamics models: the robot tracking random reference trajectories.

Each episode is one random reference (:func:`fabco_envs.random_reference`) tracked by
:class:`fabco_envs.TrackingPolicy` in the task's robot env, with obstacles out of collision
(the robot's dynamics do not depend on the scene; the table stays). Frame ``t`` holds the
pose observed before the action and the action commanded at ``t``, so
``poses[t + 1]`` is the result of ``actions[t]``. Beside the commanded twist each frame
records the *executed* one (:func:`executed_twists`): the command after the robot's rate
limiter, what the robot's motion actually answers to. The random references run up to twice
the speed limit, so many commands saturate, and a saturated command is not the action that
reproduces the motion it caused.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from fabco_envs.robot import RobotLimits, limit_twist
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_envs.tracking import TrackingPolicy, random_reference

SETTLE_STEPS = 10
"""Steps recorded after a reference ends, so the data show the robot coming to rest."""


@dataclass(frozen=True)
class RobotDataConfig:
    """How much robot data is recorded, and from which seed: the one home of these defaults
    (``record_robot_data``, ``train_dynamics_models``, ``train.py dynamics`` and the study
    read them from here)."""

    episodes: int = field(
        default=200, metadata={"help": "random references recorded (one episode each)"}
    )
    seed: int = field(default=0, metadata={"help": "episode i is drawn from (seed, i)"})


@dataclass(frozen=True)
class RobotEpisode:
    """Robot data of one episode: ``poses`` (T, 6) in m/rad, the commanded ``actions`` and
    the ``executed`` twists (T, 6 each) in m/s, rad/s (None: compute them from the commanded
    ones with :func:`executed_twists`).

    ``poses[t + 1]`` is the result of ``actions[t]``; the last frame's action is the command
    issued at the last step (its result is not recorded).
    """

    poses: np.ndarray
    actions: np.ndarray
    executed: np.ndarray | None = None


def executed_twists(actions: np.ndarray, limits: RobotLimits, dt: float) -> np.ndarray:
    """The twists (T, 6) the robot's rate limiter passes on for commanded ``actions`` (T, 6)
    (m/s, rad/s) issued from rest, one per control period ``dt`` (s): exactly what the robot
    env executes (:func:`fabco_envs.robot.limit_twist`), after clipping to the action space."""
    executed = np.empty((len(actions), 6))
    previous = np.zeros(6)
    for t, action in enumerate(np.asarray(actions, dtype=float)):
        previous = limit_twist(action, previous, limits, dt)
        executed[t] = previous
    return executed


def make_robot_env(
    env_id: TaskSpec | str, robot_limits: RobotLimits | None = None, **env_kwargs: Any
) -> gym.Env:
    """The task's robot env set up for recording robot data (no obstacles, no time limit);
    ``env_kwargs``: further env arguments (e.g. a v1 env's ``arm_limits``)."""
    spec = task_spec(env_id)
    kwargs: dict = {"max_episode_steps": None, "reset_noise_scale": 0.0}
    kwargs.update(spec.robot_data_kwargs)
    if robot_limits is not None:
        kwargs["robot_limits"] = robot_limits
    return gym.make(spec.env_id, **kwargs, **env_kwargs)


def track_episode(env: gym.Env, rng: np.random.Generator) -> RobotEpisode:
    """Track one random reference from a random start pose; return the recorded episode."""
    base = env.unwrapped
    reference = random_reference(
        base.workspace_low, base.workspace_high, rng, limits=base.robot_limits
    )
    start = reference.waypoints[0].copy()
    start[:3] = np.clip(start[:3], base.reach[0], base.reach[1])
    start[3:] = reference.pose(0.0)[3:]
    reachable = getattr(base, "reachable", None)
    if reachable is not None and not reachable(start):
        # An arm (v1) does not reach every pose of the box: it starts at the task's start
        # pose instead, and the tracking policy pulls it onto the reference.
        start = np.array(base.initial_pose, dtype=float)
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
    actions = np.array(actions)
    return RobotEpisode(
        np.array(poses), actions, executed_twists(actions, base.robot_limits, base.dt)
    )


def episode_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of episode ``index`` of a recording seeded ``seed``: each episode can be
    reproduced (or a recording resumed) on its own."""
    return np.random.default_rng([seed, index])


def robot_data_episodes(
    env_id: TaskSpec | str,
    episodes: int = RobotDataConfig.episodes,
    seed: int = RobotDataConfig.seed,
    robot_limits: RobotLimits | None = None,
    start: int = 0,
) -> Iterator[RobotEpisode]:
    """Episodes ``start .. episodes - 1`` tracked in ``env_id``, episode ``i`` drawn from
    :func:`episode_rng` ``(seed, i)``; same seed, same data."""
    env = make_robot_env(env_id, robot_limits)
    try:
        for index in range(start, episodes):
            yield track_episode(env, episode_rng(seed, index))
    finally:
        env.close()
