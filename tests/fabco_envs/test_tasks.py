"""Task rules: feasible scripted paths succeed, violations fail with the right flag."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from fabco_envs import TrackingPolicy, circle_tracing, peg_insertion
from fabco_envs.tracking import ReferenceTrajectory


def _track(env_id: str, reference: ReferenceTrajectory, **kwargs):
    env = gym.make(env_id, **kwargs)
    policy = TrackingPolicy(reference)
    obs, info = env.reset(seed=0)
    total_reward, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy(obs.astype(float)))
        total_reward += reward
    return info, total_reward, terminated


@pytest.mark.parametrize("seed", [0, 1])
def test_feasible_path_inserts_the_peg(seed: int) -> None:
    env = gym.make("fabco/PegInsertion-v0")
    policy = TrackingPolicy(peg_insertion.feasible_reference())
    obs, _ = env.reset(seed=seed)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(policy(obs.astype(float)))
        if terminated or truncated:
            break
    assert info["is_success"] and info["inserted"] and reward == 1.0 and terminated
    assert not info["obstacle_contact"] and not info["workspace_violation"]


def test_feasible_path_traces_five_laps() -> None:
    info, total_reward, terminated = _track(
        "fabco/CircleTracing-v0", circle_tracing.feasible_reference()
    )
    assert info["is_success"] and terminated and total_reward == 1.0
    assert info["laps"] == 5 and info["hausdorff"] <= 0.03


def test_lifting_above_the_workspace_fails_with_workspace_flag() -> None:
    reference = peg_insertion.feasible_reference(clearance_height=0.245)  # reachable, outside
    info, total_reward, terminated = _track("fabco/PegInsertion-v0", reference)
    assert terminated and not info["is_success"] and total_reward == 0.0
    assert info["workspace_violation"] and not info["obstacle_contact"]


def test_passing_too_low_touches_the_obstacle() -> None:
    reference = peg_insertion.feasible_reference(clearance_height=0.12)  # below the wall top
    info, _, terminated = _track("fabco/PegInsertion-v0", reference)
    assert terminated and not info["is_success"]
    assert info["obstacle_contact"] and not info["workspace_violation"]


def test_circle_too_wide_leaves_the_workspace() -> None:
    start = circle_tracing.CircleTracingEnv.initial_pose
    waypoints = np.array([start, [0.0, 0.14, 0.01, 0, 0, 0], [-0.08, 0.0, 0.01, 0, 0, 0]])
    info, _, terminated = _track(
        "fabco/CircleTracing-v0", ReferenceTrajectory.through(waypoints, speed=0.15)
    )
    assert terminated and info["workspace_violation"] and not info["is_success"]


def test_circle_far_from_the_demonstrations_fails_by_hausdorff() -> None:
    # Demonstrations were traced 50 mm further out than the drawn circle.
    shifted = circle_tracing.drawn_circle() * [1.6, 1.0, 1.0]
    info, _, terminated = _track(
        "fabco/CircleTracing-v0",
        circle_tracing.feasible_reference(),
        reference_paths=[shifted],
    )
    assert terminated and info["laps"] == 5
    assert info["hausdorff"] > 0.03 and not info["is_success"]


def test_demonstration_mode_replays_poses_without_robot_limits() -> None:
    env = gym.make("fabco/PegInsertion-v0", mode="demonstration")
    env.reset(seed=0)
    # 1 m/s upward: four times the robot's limit, executed exactly.
    start = peg_insertion.PegInsertionEnv.initial_pose
    for i in range(1, 5):
        pose = start + np.array([0, 0, 0.05 * i, 0, 0, 0])
        obs, *_ = env.step(pose)
        np.testing.assert_allclose(obs, pose, atol=1e-6)


def test_demonstration_through_the_obstacle_is_flagged_not_stopped() -> None:
    env = gym.make("fabco/PegInsertion-v0", mode="demonstration")
    env.reset(seed=0)
    path = np.linspace([0.15, 0, 0.1, 0, 0, 0], [-0.15, 0, 0.1, 0, 0, 0], 20)
    for pose in path:
        obs, _, terminated, _, info = env.step(pose)
        assert not terminated
    np.testing.assert_allclose(obs[0], -0.15, atol=1e-6)
    assert info["obstacle_contact"] and not info["is_success"]


def test_demonstration_outside_the_workspace_is_recorded_and_completes() -> None:
    reference = peg_insertion.feasible_reference(clearance_height=0.28, speed=0.5)
    env = gym.make("fabco/PegInsertion-v0", mode="demonstration")
    env.reset(seed=0)
    for pose in reference.sample(20):
        _, _, terminated, _, info = env.step(pose)
        assert not terminated
    assert info["inserted"]
    assert info["workspace_violation"] and not info["is_success"]


@pytest.mark.parametrize("env_id", ["fabco/PegInsertion-v0", "fabco/CircleTracing-v0"])
def test_demonstration_mode_goes_on_after_completion(env_id: str) -> None:
    """A demonstration is the demonstrator's to end: completing the task does not terminate
    it, ``is_success`` stays true to the end (the peg pushed on to the bottom, the pen
    lifted after the fifth lap), and robot mode still ends at completion."""
    module = peg_insertion if "Peg" in env_id else circle_tracing
    path = module.feasible_reference().sample(20)
    env = gym.make(env_id, mode="demonstration", max_episode_steps=None)
    env.reset(options={"initial_pose": path[0]})
    flags = [env.step(pose)[2:] for pose in path[1:]]
    first = next(i for i, (_, _, info) in enumerate(flags) if info["is_success"])
    assert first < len(flags) - 1 and not any(terminated for terminated, _, _ in flags)
    assert all(info["is_success"] for _, _, info in flags[first:])
    env.close()
