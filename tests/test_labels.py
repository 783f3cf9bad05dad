"""Action labels on feasible demonstrations the project's scripted demonstrator does not make.

The demonstrations come from ``demo_families.py`` (test code, noise-free versions beside the
noisy ones); the true label of a frame is the twist that makes the robot reproduce the
noise-free demonstration. Full-scale figures: ``docs/labels.md`` and
``benchmarks/labels.py``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from demo_families import FAMILIES, clean_family, family

from fabco_envs import RobotLimits
from fabco_envs.robot_data import make_robot_env, robot_data_episodes
from fabco_pipelines.recording import label_demonstration
from fabco_policies.dynamics_training import RobotEpisode, train_dynamics
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.policy_training import DIRECTION_HISTORY, train_policy
from fabco_policies.robot_prior import SERVO_TIME_CONSTANT, lag_inverted_twist, lag_lead

PEG, CIRCLE = "fabco/PegInsertion-v0", "fabco/CircleTracing-v0"
LIMITS = RobotLimits()
DT = 0.05
HELD_OUT_SEED = 100


def _true(clean: np.ndarray) -> np.ndarray:
    return lag_inverted_twist(clean, DT, LIMITS.lag + SERVO_TIME_CONSTANT)


@pytest.mark.parametrize("env_id", [PEG, CIRCLE])
def test_families_are_feasible_and_succeed_as_demonstrations(env_id) -> None:
    env = gym.make(env_id, mode="demonstration", max_episode_steps=None)
    for name in FAMILIES[env_id]:
        for clean, noisy in zip(
            clean_family(env_id, name, 3), family(env_id, name, 3), strict=True
        ):
            velocity = np.diff(clean[:, :3], axis=0) / DT
            acceleration = np.diff(velocity, axis=0) / DT
            assert np.linalg.norm(velocity, axis=1).max() <= 0.8 * LIMITS.max_linear_speed, name
            assert np.linalg.norm(acceleration, axis=1).max() <= LIMITS.max_linear_accel, name
            env.reset(options={"initial_pose": noisy[0]})
            for pose in noisy[1:]:
                _, _, terminated, _, info = env.step(pose)
                if terminated:
                    break
            assert info["is_success"], name
    env.close()


def test_true_labels_reproduce_the_demonstration_on_the_robot() -> None:
    env = make_robot_env(PEG)
    for clean in clean_family(PEG, "lift-cross-descend", 2) + clean_family(PEG, "arc", 2):
        obs, _ = env.reset(options={"initial_pose": clean[0]})
        path = [obs[:3]]
        for action in _true(clean)[:-1]:
            obs, *_ = env.step(action.astype(np.float32))
            path.append(obs[:3])
        # Open loop over the whole demonstration: the one-lag model of the robot (command
        # lag + servo) is close, not exact.
        assert np.abs(np.array(path) - clean[:, :3]).max() < 1e-3
    env.close()


def test_leading_velocity_labels_by_the_lag_makes_the_robot_follow_them() -> None:
    """Labels that follow the demonstrated motion (here its exact velocity) replayed open loop
    trail the demonstration by the robot's lag; led by the lag they stay on it."""
    env = make_robot_env(PEG)
    clean = clean_family(PEG, "lift-cross-descend", 1)[0]
    velocity = np.zeros_like(clean)
    velocity[:-1, :3] = np.diff(clean[:, :3], axis=0) / DT
    errors = []
    for labels in (velocity, lag_lead(velocity, DT, LIMITS.lag + SERVO_TIME_CONSTANT)):
        obs, _ = env.reset(options={"initial_pose": clean[0]})
        path = [obs[:3]]
        for action in labels[:-1]:
            obs, *_ = env.step(action.astype(np.float32))
            path.append(obs[:3])
        errors.append(np.abs(np.array(path) - clean[:, :3]).max())
    env.close()
    assert errors[1] < 0.3 * errors[0], errors


def test_robot_data_record_the_executed_twist() -> None:
    env = make_robot_env(CIRCLE)
    episode = next(robot_data_episodes(CIRCLE, 1, seed=4))
    env.reset(options={"initial_pose": episode.poses[0]})
    executed = []
    for action in episode.actions:
        env.step(action.astype(np.float32))
        executed.append(env.unwrapped._command.copy())
    env.close()
    np.testing.assert_allclose(episode.executed, executed, atol=1e-6)
    speeds = np.linalg.norm(episode.executed[:, :3], axis=1)
    assert speeds.max() <= LIMITS.max_linear_speed + 1e-9
    assert np.linalg.norm(episode.actions[:, :3], axis=1).max() > speeds.max()


def _label_figures(models, env_id: str, names: list[str], n: int) -> tuple[float, float, float]:
    """LCD x drift mean (mm/s), its std, and the mean per-frame error (mm/s) on moving frames."""
    drift, errors = [], []
    for name in names:
        for noisy, clean in zip(
            family(env_id, name, n, HELD_OUT_SEED),
            clean_family(env_id, name, n, HELD_OUT_SEED),
            strict=True,
        ):
            label, truth = models.feasibility(noisy).actions[:, :3], _true(clean)[:, :3]
            moving = np.linalg.norm(truth, axis=1) > 0.02
            if name == "lift-cross-descend":
                drift.append(label[moving & (np.abs(truth[:, 0]) < 0.001), 0])
            errors.append(np.abs(label - truth)[moving])
    x = np.concatenate(drift) * 1000
    return float(x.mean()), float(x.std()), float(np.vstack(errors).mean() * 1000)


def test_default_labels_do_not_drift_on_held_still_axes(peg_dynamics) -> None:
    models = peg_dynamics[0].models
    assert (models.idm_input, models.idm_target) == ("motion", "executed")
    mean, std, error = _label_figures(models, PEG, list(FAMILIES[PEG]), 4)
    assert abs(mean) <= 2.0, (mean, std)
    # 10 % of the speed limit; the measured floor of an exact lag inverse on these noisy
    # poses is higher (docs/labels.md), so the IDM has to smooth, and does.
    assert error <= 25.0, error


def test_the_papers_idm_stays_selectable() -> None:
    few = [RobotEpisode(e.poses, e.actions) for e in robot_data_episodes(PEG, 4, seed=3)]
    paper = train_dynamics(
        few, PEG, epochs=2, seed=0, progress=False,
        idm_input="paper", idm_target="commanded", pose_noise=0.0,
    ).models  # fmt: skip
    assert paper.config["idm_input"] == "paper" and paper.config["idm_past"] == 1
    labels = paper.feasibility(family(PEG, "arc", 1)[0])
    assert labels.actions.shape[1] == 6 and np.isfinite(labels.f_t).all()


def _policy_success(models, env_id: str, name: str, n: int, rollouts: int) -> int:
    """Successes of the direction-of-travel option (FPL, ``history=3``, labels led by the
    robot's lag) trained on n demonstrations of a family, over ``rollouts`` unseen start
    seeds."""
    demos = family(env_id, name, n, seed=0)
    labels = [label_demonstration(models, d) for d in demos]
    episodes = [
        {"states": d, "actions": lab.actions, "weights": lab.weight}
        for d, lab in zip(demos, labels, strict=True)
    ]
    policy, _ = train_policy(
        episodes,
        seed=0,
        progress=False,
        task=env_id,
        history=DIRECTION_HISTORY,
        label_lead=None,
    )
    info = evaluate_policy(
        policy, env_id, rollouts, seed=5000, reference_paths=[d[:, :3] for d in demos]
    )
    return sum(e["success"] for e in info["per_episode"])


@pytest.mark.slow
@pytest.mark.parametrize("name", list(FAMILIES[PEG]))
def test_peg_policies_insert_from_every_family(peg_dynamics, name) -> None:
    assert _policy_success(peg_dynamics[0].models, PEG, name, 20, 10) >= 9


@pytest.mark.slow
@pytest.mark.parametrize("name", list(FAMILIES[CIRCLE]))
def test_circle_policies_trace_from_every_family(circle_dynamics, name) -> None:
    # ease mixes both directions of tracing: the direction of travel tells them apart
    # (docs/labels.md); the pose alone blends them and stalls.
    assert _policy_success(circle_dynamics[0].models, CIRCLE, name, 8, 10) >= 9
