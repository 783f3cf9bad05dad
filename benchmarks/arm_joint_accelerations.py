"""How fast the v1 arm's joints change speed on robot episodes, with and without the limit.

Tracks the held-out robot episodes of the arm evaluation (``robot_data_episodes`` seed 1000,
the random references of the robot data) in each v1 task twice: with the controller's joint
acceleration limit (``ArmLimits.max_joint_acceleration``, Franka's published limits, the
default) and with it lifted (1e4 rad/s^2 per joint), the same references and start poses.
The joint velocities are measured from the joint positions at the control rate (at rest
before the first step); printed per task and setting: the steps, how many change a joint's
speed faster than Franka's limit (by more than 1 %: the servos follow the blended velocities
within that), and the largest ``|delta qdot_i| / (amax_i dt)``.

    MUJOCO_GL=egl uv run python benchmarks/arm_joint_accelerations.py [--episodes 20]
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np

import fabco_envs  # noqa: F401  (registers the env ids)
from fabco_envs.arm import ArmLimits
from fabco_envs.robot_episodes import episode_rng, make_robot_env, track_episode

TASKS = ("fabco/PegInsertionArm-v0", "fabco/CircleTracingArm-v0")
LIFTED = ArmLimits(max_joint_acceleration=(1e4,) * 7)


class JointRecorder(gym.Wrapper):
    """Records the arm's joint positions (7,) after every reset and step."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.positions: list[np.ndarray] = []

    def reset(self, **kwargs: Any):
        result = self.env.reset(**kwargs)
        self.positions = [self.env.unwrapped.joint_positions]
        return result

    def step(self, action: np.ndarray):
        result = self.env.step(action)
        self.positions.append(self.env.unwrapped.joint_positions)
        return result


def acceleration_ratios(task: str, arm_limits: ArmLimits, episodes: int) -> np.ndarray:
    """Per step of ``episodes`` held-out robot episodes of ``task``: the largest joint's
    ``|delta qdot| / (amax dt)`` against Franka's limits (concatenated over episodes)."""
    env = JointRecorder(make_robot_env(task, arm_limits=arm_limits))
    dt = env.unwrapped.dt
    franka = np.array(ArmLimits().max_joint_acceleration)
    ratios = []
    try:
        for index in range(episodes):
            track_episode(env, episode_rng(1000, index))
            velocity = np.diff(np.array(env.positions), axis=0) / dt
            change = np.diff(np.vstack([np.zeros((1, 7)), velocity]), axis=0)
            ratios.append((np.abs(change) / (franka * dt)).max(axis=1))
    finally:
        env.close()
    return np.concatenate(ratios)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    print(f"{'task':26s} {'joint acceleration limit':26s} {'steps':>6s} {'over':>5s} {'max':>6s}")
    for task in TASKS:
        for name, limits in (("held (default)", ArmLimits()), ("lifted", LIFTED)):
            ratios = acceleration_ratios(task, limits, args.episodes)
            over = int((ratios > 1.01).sum())
            print(f"{task:26s} {name:26s} {len(ratios):6d} {over:5d} {ratios.max():5.2f}x")


if __name__ == "__main__":
    main()
