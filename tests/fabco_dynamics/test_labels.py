"""Action labels on feasible demonstrations the project's scripted demonstrator does not make.

The demonstrations come from ``fabco_demonstrators.families`` (noise-free versions beside the
noisy ones); the true label of a frame is the twist that makes the robot reproduce the
noise-free demonstration. Full-scale figures: ``docs/labels.md`` and
``benchmarks/labels.py``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from fabco_demonstrators.families import FAMILIES, clean_family, family
from fabco_dynamics.training import RobotEpisode, train_dynamics
from fabco_envs import RobotLimits
from fabco_envs.robot_episodes import make_robot_env, robot_data_episodes
from fabco_envs.tasks import task_spec
from fabco_feasibility.robot_prior import (
    SERVO_TIME_CONSTANT,
    demonstration_commands,
    lag_inverted_twist,
    lag_lead,
    retime_to_limits,
)
from fabco_pipelines.recording import label_demonstration
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.training import DIRECTION_HISTORY, train_policy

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
                info = env.step(pose)[-1]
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


def test_retiming_keeps_feasible_demonstrations_and_the_path_of_fast_ones() -> None:
    for clean in clean_family(PEG, "arc", 2) + clean_family(CIRCLE, "pace", 1):
        same, source = retime_to_limits(clean, LIMITS, DT)
        assert np.array_equal(same, clean)
        assert np.array_equal(source, np.arange(len(clean)))
        fast = clean[::3]  # three times as fast as demonstrated: past the speed limit
        retimed, source = retime_to_limits(fast, LIMITS, DT)
        speed = np.linalg.norm(np.diff(retimed[:, :3], axis=0), axis=1) / DT
        assert speed.max() <= LIMITS.max_linear_speed * (1 + 1e-9)
        assert speed.max() >= 0.99 * LIMITS.max_linear_speed  # as fast as the robot goes
        assert np.array_equal(retimed[[0, -1]], fast[[0, -1]])
        assert source[0] == 0 and source[-1] == len(fast) - 1 and np.all(np.diff(source) > 0)
        # Every retimed pose lies on the demonstrated path, where its source index says.
        index = np.arange(len(fast))
        along = np.column_stack([np.interp(source, index, fast[:, i]) for i in range(3)])
        assert np.allclose(retimed[:, :3], along, atol=1e-12)


def test_retiming_caps_a_spin_across_the_angle_wrap() -> None:
    yaw = np.linspace(2.5, 5.5, 11)  # 0.3 rad per step (6 rad/s), through +-pi
    poses = np.zeros((11, 6))
    poses[:, 0], poses[:, 5] = 0.05, np.angle(np.exp(1j * yaw))
    retimed, _ = retime_to_limits(poses, LIMITS, DT)
    turn = np.abs(np.diff(np.unwrap(retimed[:, 5]))) / DT
    assert turn.max() <= LIMITS.max_angular_speed * (1 + 1e-9)
    assert np.unwrap(retimed[:, 5])[-1] == pytest.approx(yaw[-1])  # the whole spin, slower
    assert np.all(np.abs(retimed[:, 5]) <= np.pi)


def test_command_labels_are_the_lag_inverse_of_the_smoothed_demonstration() -> None:
    noisy = family(PEG, "lift-cross-descend", 1)[0]
    states, commands, source = demonstration_commands(noisy, LIMITS, DT)
    assert np.array_equal(source, np.arange(len(noisy)))  # feasible: not retimed
    assert np.abs(states[:, :3] - noisy[:, :3]).max() < 1e-3  # smoothed, not moved
    clean = clean_family(PEG, "lift-cross-descend", 1)[0]
    moving = np.linalg.norm(_true(clean)[:, :3], axis=1) > 0.02
    error = np.linalg.norm(commands[:, :3] - _true(clean)[:, :3], axis=1)[moving]
    assert error.mean() < 0.1 * LIMITS.max_linear_speed


def test_the_arms_commands_invert_no_lag() -> None:
    """The arm's controller has no command lag (its robot data fit a first-order response
    best at no lag): its commands are the demonstrated path's finite-difference twist."""
    assert task_spec("fabco/PegInsertionArm-v0").response_time_constant == 0.0
    assert task_spec(PEG).response_time_constant is None  # the v0 robot: its lag + servo
    noisy = family(PEG, "arc", 1)[0]
    states, commands, _ = demonstration_commands(noisy, LIMITS, DT, time_constant=0.0)
    twist = np.diff(states[:, :3], axis=0) / DT
    np.testing.assert_allclose(commands[:-1, :3], twist, atol=1e-12)
    assert np.all(commands[-1] == 0.0)  # at rest after the last pose
    # The lag lead asked of the trainer (label_lead=None) is the task's response too: none.
    episode = {"states": noisy, "actions": _true(clean_family(PEG, "arc", 1)[0])}
    policy, _ = train_policy(
        [episode], fpl=False, labels="idm", label_lead=None, epochs=1, progress=False,
        task="fabco/PegInsertionArm-v0",
    )  # fmt: skip
    raw = episode["actions"].mean(axis=0)
    np.testing.assert_allclose(policy.action_mean.numpy(), raw, rtol=1e-4, atol=1e-5)


def test_training_on_command_labels_retimes_states_and_keeps_the_weights() -> None:
    clean = clean_family(CIRCLE, "pace", 1)[0][:120]
    fast = clean[::2]
    weights = np.r_[np.ones(30), np.zeros(len(fast) - 30)]
    episode = {"states": fast, "weights": weights}
    with pytest.raises(ValueError, match="label_lead must be 0"):
        train_policy([episode], labels="commands", label_lead=0.06, epochs=1, progress=False)
    with pytest.raises(ValueError, match="labels must be one of"):
        train_policy([episode], labels="twist", epochs=1, progress=False)
    with pytest.raises(ValueError, match=r"expected a pose sequence \(T, 6\)"):
        train_policy([{"states": fast[:, :3]}], labels="commands", fpl=False, progress=False)
    _, log = train_policy([episode], labels="commands", epochs=1, progress=False, task=CIRCLE)
    retimed, _, source = demonstration_commands(fast, LIMITS, DT)
    assert len(retimed) > len(fast)
    # The weighted steps are the retimed ones whose source step had weight 1.
    assert log["n_weighted_steps"] == int(np.sum(source < 30))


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
    """Successes of the direction-of-travel option (FPL, ``history=3``, the demonstrations'
    commands as labels) trained on n demonstrations of a family, over ``rollouts`` unseen
    start seeds."""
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
        labels="commands",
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


@pytest.mark.slow
def test_circle_policies_trace_from_demonstrations_faster_than_the_robot() -> None:
    """Every other frame of the wobble family: the path twice as fast as demonstrated, past
    the robot's speed limit on most steps (as the study's subjects trace it without
    feedback). Learnt without FPL, on the retimed demonstrations' commands, the policy still
    traces the circle."""
    demos = [d[::2] for d in family(CIRCLE, "wobble", 8, seed=0)]
    episodes = [{"states": d} for d in demos]
    policy, _ = train_policy(
        episodes, fpl=False, seed=0, progress=False, task=CIRCLE,
        history=DIRECTION_HISTORY, labels="commands",
    )  # fmt: skip
    info = evaluate_policy(policy, CIRCLE, 10, seed=5000, reference_paths=[d[:, :3] for d in demos])
    assert sum(e["success"] for e in info["per_episode"]) >= 9
