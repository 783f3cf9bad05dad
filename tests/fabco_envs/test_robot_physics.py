"""The robot does not do what it is told: speed, acceleration and reach limits, contacts.

Everything is measured from observations at the control rate, as a user would.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from fabco_envs import RobotLimits
from fabco_envs.robot import (
    angular_velocity_to_euler_rates,
    clip_norm,
    euler_rates_to_angular_velocity,
    limit_twist,
)

DT = 0.05


def _rollout(env_id: str, actions: np.ndarray, initial_pose=None, **kwargs) -> np.ndarray:
    env = gym.make(env_id, max_episode_steps=10_000, **kwargs).unwrapped
    options = None if initial_pose is None else {"initial_pose": initial_pose}
    obs, _ = env.reset(seed=0, options=options)
    poses = [obs]
    for action in actions:
        obs, *_ = env.step(action)
        poses.append(obs)
    return np.array(poses, dtype=float)


def test_speed_saturates_at_the_linear_limit() -> None:
    limits = RobotLimits()
    command = np.array([2 * limits.max_linear_speed, 0, 0, 0, 0, 0], np.float32)
    start = [-0.2, 0.0, 0.1, 0, 0, 0]
    poses = _rollout(
        "fabco/PegInsertion-v0", np.tile(command, (30, 1)), start, with_obstacles=False
    )
    speed = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / DT
    cruise = speed[15:]
    assert np.all(cruise <= 1.05 * limits.max_linear_speed)
    assert np.all(cruise >= 0.95 * limits.max_linear_speed)


def test_diagonal_speed_is_limited_in_norm() -> None:
    limits = RobotLimits()
    command = np.array([0.5, 0.5, 0.0, 0, 0, 0], np.float32)
    poses = _rollout(
        "fabco/PegInsertion-v0",
        np.tile(command, (25, 1)),
        [-0.2, -0.12, 0.1, 0, 0, 0],
        with_obstacles=False,
    )
    speed = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / DT
    assert speed.max() <= 1.05 * limits.max_linear_speed


def test_angular_speed_saturates() -> None:
    limits = RobotLimits()
    command = np.array([0, 0, 0, 0, 0, 2 * limits.max_angular_speed], np.float32)
    poses = _rollout("fabco/PegInsertion-v0", np.tile(command, (20, 1)), [0.0, 0.0, 0.2, 0, 0, 0])
    yaw_rate = np.abs(np.diff(np.unwrap(poses[:, 5]))) / DT
    assert np.all(yaw_rate[10:] <= 1.05 * limits.max_angular_speed)
    assert np.all(yaw_rate[10:] >= 0.95 * limits.max_angular_speed)


def test_acceleration_is_limited() -> None:
    limits = RobotLimits()
    command = np.array([0.25, 0, 0, 0, 0, 0], np.float32)
    actions = np.vstack([np.tile(command, (20, 1)), np.tile(-command, (20, 1))])
    poses = _rollout(
        "fabco/PegInsertion-v0", actions, [-0.2, 0.0, 0.1, 0, 0, 0], with_obstacles=False
    )
    velocity = np.diff(poses[:, 0]) / DT
    acceleration = np.abs(np.diff(velocity)) / DT
    assert acceleration.max() <= 1.05 * limits.max_linear_accel
    # It does accelerate at the limit (not just slowly): 0 -> 0.25 m/s takes ~0.25 s.
    assert velocity[8] >= 0.2


def test_custom_limits_are_honoured() -> None:
    limits = RobotLimits(max_linear_speed=0.1)
    command = np.array([0.4, 0, 0, 0, 0, 0], np.float32)
    poses = _rollout(
        "fabco/PegInsertion-v0",
        np.tile(command, (20, 1)),
        [-0.2, 0.0, 0.1, 0, 0, 0],
        robot_limits=limits,
        with_obstacles=False,
    )
    speed = np.abs(np.diff(poses[:, 0])) / DT
    assert speed[-5:].min() >= 0.095 and speed.max() <= 0.105


def test_peg_stops_at_the_obstacle() -> None:
    # Tip at 0.10 m, below the 0.15 m wall top, pushed at 2x the speed limit into the wall
    # face at x = +0.01 m for 4 s.
    command = np.array([-0.5, 0, 0, 0, 0, 0], np.float32)
    env = gym.make("fabco/PegInsertion-v0", max_episode_steps=10_000).unwrapped
    env.reset(seed=0, options={"initial_pose": [0.08, 0.0, 0.10, 0, 0, 0]})
    xs = []
    for _ in range(80):
        obs, _, terminated, _, info = env.step(command)
        xs.append(obs[0])
    wall_face, peg_half_width = 0.01, 0.0015
    penetration = wall_face + peg_half_width - min(xs)
    assert penetration < 0.002
    assert info["obstacle_contact"] is True and terminated


def test_peg_stops_at_the_table() -> None:
    command = np.array([0, 0, -0.5, 0, 0, 0], np.float32)
    poses = _rollout("fabco/CircleTracing-v0", np.tile(command, (60, 1)), [0.0, 0.0, 0.05, 0, 0, 0])
    assert poses[:, 2].min() > -0.002


def test_robot_cannot_leave_its_reachable_box() -> None:
    command = np.array([0, 0.5, 0.5, 0, 0, 0], np.float32)
    env = gym.make("fabco/PegInsertion-v0", max_episode_steps=10_000, with_obstacles=False)
    env.reset(seed=0, options={"initial_pose": [0.1, 0.1, 0.2, 0, 0, 0]})
    reach = env.unwrapped.reach
    highest = np.zeros(3)
    for _ in range(40):
        obs, *_ = env.step(command)
        highest = np.maximum(highest, obs[:3])
    assert highest[1] <= reach[1, 1] + 0.002 and highest[2] <= reach[1, 2] + 0.002
    assert highest[1] >= reach[1, 1] - 0.002  # it got there: past the workspace, up to reach


@pytest.mark.parametrize("lag", [0.02, 0.1])
def test_lag_delays_motion(lag: float) -> None:
    command = np.array([0.1, 0, 0, 0, 0, 0], np.float32)
    poses = _rollout(
        "fabco/PegInsertion-v0",
        np.tile(command, (3, 1)),
        [-0.2, 0.0, 0.1, 0, 0, 0],
        robot_limits=RobotLimits(lag=lag, max_linear_accel=100.0),
        with_obstacles=False,
    )
    env = gym.make("fabco/PegInsertion-v0").unwrapped
    servo = env.model.body("peg").mass[0] / env.model.actuator("vx").gainprm[0]  # m / kv, s
    first_step = poses[1, 0] - poses[0, 0]
    # Step input through the command lag and the servo's own first-order response.
    t = DT
    expected = 0.1 * (
        t
        - (lag + servo)
        + (lag**2 * np.exp(-t / lag) - servo**2 * np.exp(-t / servo)) / (lag - servo)
    )
    assert first_step == pytest.approx(expected, rel=0.15)


def test_clip_norm_caps_each_vector_and_keeps_short_ones() -> None:
    rng = np.random.default_rng(0)
    vectors = rng.normal(0.0, 1.0, (200, 3))
    limits = rng.uniform(0.5, 2.0, (200, 1))
    out = clip_norm(vectors, limits)
    norms = np.linalg.norm(vectors, axis=1, keepdims=True)
    short = norms[:, 0] <= limits[:, 0]
    assert np.array_equal(out[short], vectors[short])
    np.testing.assert_allclose(np.linalg.norm(out[~short], axis=1), limits[~short, 0], rtol=1e-15)
    np.testing.assert_allclose(
        out[~short] / np.linalg.norm(out[~short], axis=1)[:, None],
        vectors[~short] / norms[~short],
        rtol=1e-12,
    )
    assert np.array_equal(clip_norm(np.zeros((1, 3)), 1.0), np.zeros((1, 3)))
    inside = vectors[short]
    kept = clip_norm(inside, limits[short])  # every vector inside: returned as it is, a copy
    assert np.array_equal(kept, inside) and not np.shares_memory(kept, inside)
    on_limit = vectors[:1] / np.linalg.norm(vectors[:1])
    assert np.linalg.norm(clip_norm(on_limit * (1 + 1e-13), 1.0)) <= 1.0


def test_euler_rates_invert_the_rate_matrix_one_pose_or_many() -> None:
    rng = np.random.default_rng(1)
    euler = rng.uniform(-1.0, 1.0, (50, 3))
    rates = rng.normal(0.0, 1.0, (50, 3))
    omega = np.array(
        [euler_rates_to_angular_velocity(e, r) for e, r in zip(euler, rates, strict=True)]
    )
    back = angular_velocity_to_euler_rates(euler, omega)
    np.testing.assert_allclose(back, rates, atol=1e-12)
    for i in range(len(euler)):  # one pose takes a path of its own: the same numbers
        assert np.array_equal(back[i], angular_velocity_to_euler_rates(euler[i], omega[i]))


def test_limit_twist_is_the_speed_cap_then_the_acceleration_cap() -> None:
    """``previous + clip_norm(clip_norm(command, speed) - previous, accel * dt)`` per part,
    to the last bit, with parts inside, on and past each limit."""
    limits, dt = RobotLimits(), 0.05
    speed = np.array([[limits.max_linear_speed], [limits.max_angular_speed]])
    accel = np.array([[limits.max_linear_accel], [limits.max_angular_accel]]) * dt
    rng = np.random.default_rng(2)
    for scale in (0.01, 0.1, 1.0, 10.0):
        for _ in range(200):
            command, previous = rng.normal(0.0, scale, (2, 6))
            target = clip_norm(command.reshape(2, 3), speed)
            prev = previous.reshape(2, 3)
            expected = (prev + clip_norm(target - prev, accel)).reshape(6)
            assert np.array_equal(limit_twist(command, previous, limits, dt), expected)
