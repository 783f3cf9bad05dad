"""Random reference trajectories and the tracking policy used to record robot data."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from fabco_envs import PegInsertionEnv, RobotLimits, TrackingPolicy, random_reference
from fabco_envs.tracking import minimum_jerk

LOW, HIGH = PegInsertionEnv.workspace_low, PegInsertionEnv.workspace_high


def test_same_seed_same_reference() -> None:
    a = random_reference(LOW, HIGH, np.random.default_rng(5))
    b = random_reference(LOW, HIGH, np.random.default_rng(5))
    c = random_reference(LOW, HIGH, np.random.default_rng(6))
    assert np.array_equal(a.sample(20), b.sample(20))
    assert not np.array_equal(a.waypoints, c.waypoints)


def test_reference_speeds_span_slow_to_beyond_the_limit() -> None:
    limit = RobotLimits().max_linear_speed
    speeds = []
    for seed in range(30):
        poses = random_reference(LOW, HIGH, np.random.default_rng(seed)).sample(20)
        speeds.append(np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) * 20)
    speeds = np.concatenate(speeds)
    assert np.mean(speeds < 0.5 * limit) > 0.3
    assert np.mean(speeds > 1.5 * limit) > 0.05


def test_waypoints_stay_near_the_workspace_and_above_the_table() -> None:
    for seed in range(10):
        reference = random_reference(LOW, HIGH, np.random.default_rng(seed), overshoot=0.04)
        positions = reference.waypoints[:, :3]
        assert np.all(positions >= LOW - 0.04 - 1e-9) and np.all(positions <= HIGH + 0.04 + 1e-9)
        assert np.all(positions[:, 2] >= LOW[2])


def test_tracking_follows_a_slow_reference_closely() -> None:
    rng = np.random.default_rng(0)
    start = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    reference = random_reference(
        LOW, HIGH, rng, start_pose=start, speed_factor_range=(0.2, 0.3), overshoot=0.0
    )
    env = gym.make("fabco/PegInsertion-v0", with_obstacles=False, max_episode_steps=10_000)
    obs, _ = env.reset(seed=0, options={"initial_pose": start})
    policy = TrackingPolicy(reference)
    errors = []
    while policy.time <= reference.duration:
        target = reference.pose(policy.time + policy.dt)
        obs, *_ = env.step(policy(obs.astype(float)))
        errors.append(np.linalg.norm(obs[:3] - target[:3]))
    assert np.median(errors) < 0.01


def test_minimum_jerk_rises_from_rest_to_rest() -> None:
    u = np.linspace(0.0, 1.0, 201)
    s = minimum_jerk(u)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) > 0)
    speed = np.gradient(s, u)
    assert abs(speed[0]) < 1e-3 and abs(speed[-1]) < 1e-3
    assert speed.max() == pytest.approx(1.875, abs=1e-3)  # peak / mean speed, at u = 0.5
    assert minimum_jerk(-0.5) == 0.0 and minimum_jerk(1.5) == 1.0
    assert [minimum_jerk(float(v)) for v in u] == s.tolist()  # floats as arrays
