"""The kinematic estimator of the v1 arm: its maths, the held-out arm sets, online use,
models that know their robot, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from huggingface_hub import HfApi
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from fabco_demonstrators.families import FAMILIES, family
from fabco_dynamics.active_data import active_robot_data, disagreement, reference_poses
from fabco_dynamics.arm_sets import (
    arm_evaluation_sets,
    controller_joint_rates,
    evaluate_arm_feasibility,
    joint_limit_motion,
    past_reach_motion,
    reachable,
)
from fabco_dynamics.executed_motions import CandidateMotion, execute
from fabco_dynamics.models import DEFAULT_SIGMA_LIMIT, DynamicsModels
from fabco_dynamics.online import OnlineFeasibility
from fabco_dynamics.training import train_dynamics
from fabco_envs.arm import ARM_JOINTS, joint_speed_caps
from fabco_envs.robot_episodes import make_robot_env, robot_data_episodes
from fabco_envs.tasks import task_spec
from fabco_envs.workspace import workspace_excess
from fabco_feasibility.arm_chain import MUJOCO_ROTATIONS, KinematicChain
from fabco_feasibility.arm_kinematics import (
    MUJOCO_BATCH,
    ArmKinematics,
    euler_matrices,
    rotation_vectors,
)
from fabco_feasibility.arm_scores import (
    ARM_SLACK,
    KinematicTrace,
    acceleration_scale,
    joint_rates,
    null_directions,
    pose_twists,
    reach_excess_pose,
    self_motion_scale,
    unmade_step,
    velocity_scale,
)
from fabco_feasibility.scores import haptic_pwm, step_weights
from fabco_hub.models import load_model

from support.hub_server import HubServer, hub_server_fixture  # noqa: F401

PEG_V1 = "fabco/PegInsertionArm-v0"
PEG_V0 = "fabco/PegInsertion-v0"
SMALL = {"episodes": 12, "epochs": 10}
"""Robot references and epochs of the tests' v1 models (the kinematic terms do not depend on
them; the learned terms are only calibrated)."""

finite = st.floats(-3.0, 3.0, allow_nan=False)


# ----------------------------------------------------------------------------- the maths
@given(arrays(np.float64, (5, 3), elements=finite))
def test_euler_matrices_are_extrinsic_xyz(euler: np.ndarray) -> None:
    expected = Rotation.from_euler("xyz", euler).as_matrix()
    np.testing.assert_allclose(euler_matrices(euler), expected, atol=1e-12)


@given(arrays(np.float64, (4, 3), elements=st.floats(-1.7, 1.7, allow_nan=False)))
def test_rotation_vectors_invert_the_exponential(vectors: np.ndarray) -> None:
    matrices = Rotation.from_rotvec(vectors).as_matrix()
    np.testing.assert_allclose(rotation_vectors(matrices), vectors, atol=1e-9)


@given(arrays(np.float64, (MUJOCO_ROTATIONS + 4, 3), elements=finite))
def test_few_and_many_rotations_give_the_same_numbers(euler: np.ndarray) -> None:
    # Few rotations go through MuJoCo's C functions, many through numpy: one result.
    euler[0] = [np.pi - 1e-9, 0.0, 0.0]  # a half turn, where the axis comes from the quaternion
    euler[1] = 0.0
    many = euler_matrices(euler)
    few = np.concatenate([euler_matrices(euler[i : i + 2]) for i in range(0, len(euler), 2)])
    np.testing.assert_allclose(few, many, atol=1e-15)
    vectors = rotation_vectors(many)
    few_vectors = np.concatenate(
        [rotation_vectors(many[i : i + 3]) for i in range(0, len(many), 3)]
    )
    np.testing.assert_allclose(few_vectors, vectors, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(vectors[0]), np.pi - 1e-9, atol=1e-12)
    assert np.array_equal(vectors[1], np.zeros(3))


@given(
    arrays(np.float64, (3, 6, 7), elements=finite),
    arrays(np.float64, (3, 6), elements=st.floats(-0.5, 0.5, allow_nan=False)),
)
def test_joint_rates_produce_the_twist_where_the_jacobian_is_well_conditioned(
    jacobian: np.ndarray, twists: np.ndarray
) -> None:
    singular = np.linalg.svd(jacobian, compute_uv=False)[:, -1]
    rates = joint_rates(jacobian, twists)
    for t in np.flatnonzero(singular > 0.1):
        np.testing.assert_allclose(jacobian[t] @ rates[t], twists[t], atol=1e-5)


@given(arrays(np.float64, (6, 7), elements=st.floats(-20.0, 20.0, allow_nan=False)))
def test_velocity_scale_is_the_largest_share_within_the_caps(rates: np.ndarray) -> None:
    caps = np.full((6, 7), 2.0)
    scale = velocity_scale(rates, caps)
    assert np.all((scale >= 0) & (scale <= 1))
    scaled = np.abs(rates) * scale[:, None]
    assert np.all(scaled <= caps * (1 + ARM_SLACK) + 1e-9)
    within = np.all(np.abs(rates) <= caps * (1 + ARM_SLACK), axis=1)
    assert np.all(scale[within] == 1.0)
    # No larger share fits: some joint sits at its cap where the scale is below 1.
    tight = scale < 1
    assert np.allclose(scaled[tight].max(axis=1), 2.0 * (1 + ARM_SLACK))


@given(arrays(np.float64, (4, 6, 7), elements=finite))
def test_null_directions_are_the_self_motion_of_a_full_rank_jacobian(jacobian: np.ndarray) -> None:
    null = null_directions(jacobian)
    singular = np.linalg.svd(jacobian, compute_uv=False)[:, -1]
    for t in np.flatnonzero(singular > 1e-3):
        np.testing.assert_allclose(np.linalg.norm(null[t]), 1.0)
        np.testing.assert_allclose(jacobian[t] @ null[t], 0.0, atol=1e-9)
    lost = jacobian.copy()
    lost[:, 5] = lost[:, 4]  # two equal rows: no unique self-motion
    assert np.all(null_directions(lost) == 0.0)


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, (6, 7), elements=st.floats(-0.3, 0.3, allow_nan=False)),
    st.permutations(range(7)),
    arrays(np.float64, (6,), elements=st.floats(-3.0, 3.0, allow_nan=False)),
    arrays(np.float64, (7,), elements=st.floats(0.01, 2.0, allow_nan=False)),
    arrays(np.float64, (7,), elements=st.floats(0.01, 2.0, allow_nan=False)),
)
@example(  # joint 7 at its range's end towards which the least-norm rates move it
    np.eye(6, 7, 1), list(range(7)), np.full(6, 1.0), np.full(7, 2.0), np.r_[np.full(6, 2.0), 0.0]
)
def test_self_motion_scale_is_the_largest_share_any_joint_rates_allow(
    perturbation: np.ndarray,
    columns: list[int],
    twist: np.ndarray,
    below: np.ndarray,
    above: np.ndarray,
) -> None:
    # A well-conditioned Jacobian: six unit columns (in any order) and a small perturbation.
    jacobian = np.eye(6, 7)[:, columns] + perturbation
    assume(np.linalg.svd(jacobian, compute_uv=False)[-1] > 0.05)
    assume(np.abs(twist).max() > 1e-3)  # the LP solver's tolerances are absolute
    rates = joint_rates(jacobian[None], twist[None])
    lower, upper = -below[None], above[None]
    scale, whole = self_motion_scale(rates, jacobian[None], lower, upper)
    null = null_directions(jacobian[None])[0]
    # The linear programme max s: lower <= s a + lambda n <= upper, 0 <= s <= 1.
    columns = np.column_stack([rates[0], null])
    best = linprog(
        [-1.0, 0.0],
        A_ub=np.vstack([columns, -columns]),
        b_ub=np.concatenate([above, below]),
        bounds=[(0.0, 1.0), (None, None)],
    )
    assert best.status == 0
    # HiGHS holds the constraints to 1e-7 (absolute), so its optimum is only that close.
    assert scale[0] == pytest.approx(best.x[0], abs=1e-6)
    # The rates reach that share within the bounds and make the same tool twist.
    made = scale[0] * whole[0]
    assert np.all(made <= above + 1e-7) and np.all(made >= -below - 1e-7)
    np.testing.assert_allclose(jacobian @ whole[0], jacobian @ rates[0], atol=1e-7)
    # Without self-motion (no null direction) it is the share of the least-norm rates.
    plain = velocity_scale(rates, np.where(rates > 0, upper, -lower), slack=0.0)
    assert scale[0] >= plain[0] - 1e-12
    if plain[0] == 1.0:
        np.testing.assert_array_equal(whole, rates)


@given(arrays(np.float64, (8, 7), elements=st.floats(-5.0, 5.0, allow_nan=False)))
def test_acceleration_scale_bounds_the_change_of_joint_rates(rates: np.ndarray) -> None:
    limits = np.full(7, 10.0)
    scale = acceleration_scale(rates, limits, 0.05)
    change = np.abs(np.diff(np.vstack([np.zeros((1, 7)), rates]), axis=0))
    assert np.all(change * scale[:, None] <= 10.0 * 0.05 * (1 + ARM_SLACK) + 1e-9)
    assert np.all(scale[np.all(change <= 0.5 * (1 + ARM_SLACK), axis=1)] == 1.0)


@given(
    arrays(np.float64, (6, 6), elements=st.floats(-0.02, 0.02, allow_nan=False)),
    arrays(np.float64, (6,), elements=st.floats(0.0, 1.0, allow_nan=False)),
    arrays(np.float64, (6,), elements=st.floats(0.0, 1.0, allow_nan=False)),
)
def test_unmade_step_is_the_share_of_the_step_the_arm_cannot_make(
    steps: np.ndarray, s_velocity: np.ndarray, s_accel: np.ndarray
) -> None:
    unmade = unmade_step(steps, s_velocity, s_accel)
    assert np.all(unmade >= 0)
    np.testing.assert_array_equal(unmade_step(steps, np.ones(6), np.ones(6)), 0.0)
    np.testing.assert_allclose(unmade_step(steps, np.zeros(6), np.ones(6)), np.abs(steps))


@given(arrays(np.float64, (5, 6), elements=st.floats(-0.1, 0.1, allow_nan=False)))
def test_reach_excess_counts_only_past_the_tolerance(residual: np.ndarray) -> None:
    excess = reach_excess_pose(residual)
    tolerance = np.array([0.001] * 3 + [0.01] * 3)
    np.testing.assert_allclose(excess, np.maximum(np.abs(residual) - tolerance, 0.0))
    np.testing.assert_array_equal(reach_excess_pose(residual * 0.0), 0.0)


def test_speed_caps_close_at_the_end_of_a_joint_range() -> None:
    joint_range = np.array([[-1.0, 1.0]] * 7)
    q = np.zeros((2, 7))
    q[1, 0] = 1.0 - 0.01  # joint 1 at its range's end less the margin
    rates = np.ones((2, 7))
    caps = joint_speed_caps(q, rates, joint_range, np.full(7, 2.0), 0.01, 0.05)
    assert caps[0, 0] == 2.0
    assert caps[1, 0] == 0.0  # moving on towards the end: no speed left
    away = joint_speed_caps(q, -rates, joint_range, np.full(7, 2.0), 0.01, 0.05)
    assert away[1, 0] == 2.0


# ----------------------------------------------------------------------------- the arm model
@pytest.fixture(scope="module")
def kinematics() -> ArmKinematics:
    return ArmKinematics(PEG_V1)


def test_the_arm_follows_poses_of_its_own_joint_path(kinematics: ArmKinematics) -> None:
    path = kinematics.home + np.linspace(0, 1, 40)[:, None] * np.array(
        [0.3, -0.2, 0.2, 0.3, -0.3, 0.2, 0.5]
    )
    poses = []
    for q in path:
        kinematics.solve(kinematics.tool_pose(), q, 0)  # sets q, computes FK
        poses.append(kinematics.tool_pose())
    trace = kinematics.follow(np.array(poses))
    assert np.abs(trace.residual[:, :3]).max() < 1e-4
    assert np.abs(trace.residual[:, 3:]).max() < 1e-3
    penalty = kinematics.penalty(np.array(poses), 0.05, (0.002, 0.01), trace=trace)
    assert np.exp(-penalty).min() > 0.99  # slow joint motion within every limit


_ARM: list[ArmKinematics] = []


def _arm() -> ArmKinematics:
    """One arm model for the hypothesis tests (built once: fixtures do not mix with given)."""
    if not _ARM:
        _ARM.append(ArmKinematics(PEG_V1))
    return _ARM[0]


@settings(deadline=None, max_examples=20)
@given(st.integers(0, 2**31 - 1))
def test_the_numpy_chain_is_mujocos_kinematics(seed: int) -> None:
    arm = _arm()
    low, high = arm.joint_range.T
    q = np.random.default_rng(seed).uniform(low - 0.5, high + 0.5, (MUJOCO_BATCH, 7))
    batched = arm.chain.forward(q)
    for i in range(len(q)):
        one = arm.forward_kinematics(q[i : i + 1])  # MuJoCo's mj_kinematics / mj_jacSite
        np.testing.assert_allclose(batched.position[i], one.position[0], atol=1e-12)
        np.testing.assert_allclose(batched.rotation[i], one.rotation[0], atol=1e-12)
        np.testing.assert_allclose(batched.jacobian[i], one.jacobian[0], atol=1e-12)


def test_the_chain_refuses_a_joint_list_that_is_not_the_arm(kinematics: ArmKinematics) -> None:
    with pytest.raises(ValueError, match="panda0_link7: the chain needs at most one hinge of"):
        KinematicChain(kinematics.model, kinematics.site, ARM_JOINTS[:6])


def _random_walks(seed: int, n: int) -> list[np.ndarray]:
    """n pose sequences of 1-60 poses wandering (2-8 mm, 0.01-0.05 rad a step) from the
    poses the arm holds at random configurations near its home posture."""
    arm = _arm()
    rng = np.random.default_rng(seed)
    walks = []
    for _ in range(n):
        arm.solve(arm.tool_pose(), arm.home + rng.normal(0.0, 0.4, 7), 0)
        steps = rng.normal(0.0, 1.0, (int(rng.integers(1, 61)), 6)) * np.repeat(
            rng.uniform([0.002, 0.01], [0.008, 0.05]), 3
        )
        steps[0] = 0.0
        walks.append(arm.tool_pose() + np.cumsum(steps, axis=0))
    return walks


def _assert_same_trace(arm: ArmKinematics, a: KinematicTrace, b: KinematicTrace) -> None:
    """The numpy chain and MuJoCo differ by ~1e-15, which can move a pose across the IK's
    convergence test (1e-5 m / 1e-4 rad): one step more or less, a change well under it, so
    1e-4 is the tolerance. At a joint's range end the step is scaled down, and where that
    scaling starts is decided by the same rounding, after which the two part by an amount
    that depends on the machine's floating-point kernels (5e-5 rad on one machine, 2.5e-4 on
    another, on a random walk scraping joint 4's range end): a trace that comes within
    1 mrad of a range end is held to 1e-3 rad, a tenth of the 10 mrad the scores' sigmas see."""
    low = arm.joint_range[:, 0] + arm.limits.joint_margin
    high = arm.joint_range[:, 1] - arm.limits.joint_margin
    at_end = any(np.any((t.q <= low + 1e-3) | (t.q >= high - 1e-3)) for t in (a, b))
    tolerance = 1e-3 if at_end else 1e-4
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=tolerance)
    np.testing.assert_allclose(a.residual, b.residual, rtol=0, atol=tolerance)
    np.testing.assert_allclose(a.jacobian, b.jacobian, rtol=0, atol=tolerance)


@settings(deadline=None, max_examples=15)
@given(st.integers(0, 2**31 - 1))
@example(685634746)  # a walk that scrapes joint 4's range end
def test_following_many_sequences_at_once_is_following_each_alone(seed: int) -> None:
    sequences = _random_walks(seed, MUJOCO_BATCH + 3)
    arm = _arm()
    together = arm.follow_many(sequences)
    for poses, trace in zip(sequences, together, strict=True):
        _assert_same_trace(arm, trace, arm.follow(poses))
    # Scored end to end in one pass, each sequence's terms are its own.
    pairs = zip(sequences, together, strict=True)
    alone = [arm.penalty(p, 0.05, (0.002, 0.01), trace=t) for p, t in pairs]
    joined = arm.penalty_many(sequences, together, 0.05, (0.002, 0.01))
    np.testing.assert_allclose(joined, np.concatenate(alone), rtol=0, atol=1e-12)


def test_batched_following_holds_at_joint_limits_and_past_reach(
    kinematics: ArmKinematics,
) -> None:
    episode = next(robot_data_episodes(PEG_V1, 1, seed=1000)).poses
    rng = np.random.default_rng(3)
    sequences = [
        joint_limit_motion(kinematics, episode, rng, 0.05, task_spec(PEG_V1)).poses,
        past_reach_motion(kinematics, episode, rng, 0.05).poses,
        episode + [0.0, -0.3, 0.0, 0.0, 0.0, 0.0],  # 0.3 m further from the base
        episode[:1],
        *_random_walks(7, MUJOCO_BATCH),
    ]
    starts = [None, kinematics.home, None, None, *[None] * MUJOCO_BATCH]
    together = kinematics.follow_many(sequences, starts)
    for poses, start, trace in zip(sequences, starts, together, strict=True):
        _assert_same_trace(kinematics, trace, kinematics.follow(poses, start))
    # The cases the test is about: a joint held at its range's end, poses left unreached.
    low = kinematics.joint_range[:, 0] + kinematics.limits.joint_margin
    high = kinematics.joint_range[:, 1] - kinematics.limits.joint_margin
    q = together[0].q
    assert np.isclose(q, low, atol=1e-9).any() or np.isclose(q, high, atol=1e-9).any()
    assert np.abs(together[1].residual[:, :3]).max() > 0.04
    assert np.linalg.norm(together[2].residual[:, :3], axis=1).max() > 0.1
    # Much further out (0.6 m: the arm stretched straight, at its singularity) the damped
    # Gauss-Newton steps amplify rounding and the two need not agree; both leave every pose
    # far from reached (f ~ 0: 50 mm is 25 sigma_reach).
    far = episode + [0.0, -0.6, 0.0, 0.0, 0.0, 0.0]
    for trace in (kinematics.follow(far), kinematics.follow_many([far] * MUJOCO_BATCH)[0]):
        assert np.linalg.norm(trace.residual[:, :3], axis=1).min() > 0.05


def test_motion_the_arm_makes_near_a_range_end_keeps_its_arm_terms_small(
    kinematics: ArmKinematics,
) -> None:
    # Robot episode 2 of seed 0 (the env's own arm executed it): joint 7 runs towards its
    # range's end, so the least-norm rates alone hit the joint's shrinking speed cap.
    poses = list(robot_data_episodes(PEG_V1, 3, seed=0))[2].poses
    trace = kinematics.follow(poses)
    rates = joint_rates(trace.jacobian, pose_twists(poses, 0.05))
    limits = (kinematics.joint_range, kinematics.max_velocity, kinematics.limits.joint_margin)
    caps = joint_speed_caps(trace.q, rates, *limits, 0.05)
    assert velocity_scale(rates, caps).min() < 0.6
    # With the self-motion taking over, no step but the final stop (which the arm never
    # made) is pushed below weight 1 by the arm terms: exp(-0.357) = 0.7 = kappa.
    penalty = kinematics.penalty(poses, 0.05, DEFAULT_SIGMA_LIMIT, trace=trace)
    assert penalty[:-1].max() < -np.log(0.7)


def test_the_estimator_is_for_arm_tasks_only() -> None:
    with pytest.raises(ValueError, match="has no arm"):
        DynamicsModels("fabco/PegInsertion-v0", estimator="kinematic")


# ----------------------------------------------------------------------------- trained models
@pytest.fixture(scope="module")
def arm_models() -> DynamicsModels:
    episodes = list(robot_data_episodes(PEG_V1, SMALL["episodes"], seed=1))
    result = train_dynamics(episodes, PEG_V1, epochs=SMALL["epochs"], seed=0, progress=False)
    return result.models


@pytest.fixture(scope="module")
def arm_sets() -> dict:
    return arm_evaluation_sets(PEG_V1, list(robot_data_episodes(PEG_V1, 3, seed=1000)), seed=0)


def test_v1_models_default_to_the_kinematic_estimator(arm_models: DynamicsModels) -> None:
    assert arm_models.estimator == "kinematic"
    assert arm_models.robot["mjcf_sha256"]
    assert arm_models.robot["arm_limits"]["max_joint_velocity"][0] == pytest.approx(2.175)


def test_held_out_sets_hold_what_they_say(arm_sets: dict, kinematics: ArmKinematics) -> None:
    assert all(arm_sets[name] for name in arm_sets), {k: len(v) for k, v in arm_sets.items()}
    assert not any(m.infeasible.any() for m in arm_sets["feasible"])
    # The stop after a robot episode's last pose was never executed, and the task forbids the
    # steps to a pose past the workspace: neither is scored.
    low, high = task_spec(PEG_V1).workspace
    for motion in arm_sets["feasible"]:
        outside = np.any(workspace_excess(motion.poses[:, :3], low, high) > 0, axis=1)
        expected = np.append(outside[1:], True)
        np.testing.assert_array_equal(motion.unlabelled, expected)
    starts = [kinematics.home]
    for motion in arm_sets["past_reach_50mm"]:
        far = motion.poses[np.flatnonzero(motion.infeasible) + 1]
        assert not reachable(kinematics, far[len(far) // 2], starts)
    low, high = task_spec(PEG_V1).workspace
    for motion in arm_sets["unreachable_orientation"]:
        turned = motion.poses[np.flatnonzero(motion.infeasible) + 1]
        assert np.all((turned[:, :3] >= low) & (turned[:, :3] <= high))  # inside the box
        assert not reachable(kinematics, turned[len(turned) // 2], starts)


def test_the_simulated_arm_cannot_follow_the_joint_limit_motion(
    kinematics: ArmKinematics,
) -> None:
    """Where the env's arm follows a spin past joint 7's range (its controller lets the other
    joints take over), the set leaves it out; each motion it keeps, executed in the env,
    follows the spin up to the labelled steps and stops there."""
    episodes = list(robot_data_episodes(PEG_V1, 4, seed=1000))
    rng = np.random.default_rng(0)
    built = [
        joint_limit_motion(kinematics, e.poses, rng, 0.05, task_spec(PEG_V1)) for e in episodes
    ]
    built = [m for m in built if m is not None and m.infeasible.any()]
    kept = arm_evaluation_sets(PEG_V1, episodes, seed=0)["joint_limit"]
    assert kept and len(kept) <= len(built)
    env = make_robot_env(PEG_V1)
    try:
        for motion in kept:
            run = execute(env, CandidateMotion("joint_limit", motion.poses))
            assert not run.followed
            yaw = np.append(motion.poses[:1, 5], run.executed[:, 5])[: len(motion.poses)]
            lag = np.abs(np.angle(np.exp(1j * (motion.poses[: len(yaw), 5] - yaw))))
            infeasible = np.flatnonzero(motion.infeasible)
            assert lag[: infeasible[0]].max() < 0.1  # follows the spin up to the limit
            assert np.median(lag[infeasible]) > 0.1  # stops there while the motion goes on
    finally:
        env.close()


def test_the_controller_needs_no_joint_past_its_speed_limit_for_executed_motion(
    kinematics: ArmKinematics,
) -> None:
    """The singularity set's labelling rule (the arm's controller on the arm's own branch)
    does not flag what the simulated arm executed, and flags a sprint past its reach."""
    poses = next(robot_data_episodes(PEG_V1, 1, seed=1001)).poses
    rates = controller_joint_rates(PEG_V1, poses, 0.05)
    caps = np.repeat(kinematics.max_velocity[None], len(poses), axis=0)
    assert np.mean(velocity_scale(rates, caps, ARM_SLACK) < 1.0) < 0.02
    fast = np.vstack([poses[:1], poses[:1] + [0.0, 0.0, 0.02, 0.0, 0.0, 1.5]])  # yaw at 30 rad/s
    rates = controller_joint_rates(PEG_V1, fast, 0.05)
    assert velocity_scale(rates, caps[:2], ARM_SLACK)[0] < 1.0


def test_kinematic_estimator_separates_every_arm_set(
    arm_models: DynamicsModels, arm_sets: dict
) -> None:
    figures = evaluate_arm_feasibility(arm_models, arm_sets)
    assert figures["feasible"]["weight_one_share"] >= 0.9
    for name in ("overspeed_2x", "past_reach_50mm", "unreachable_orientation", "joint_limit"):
        assert figures[name]["auroc"] >= 0.9, (name, figures[name])
        assert figures[name]["median_f"] < 0.3, (name, figures[name])


def test_feasible_demonstrations_of_unseen_shapes_score_feasible_on_the_arm(
    arm_models: DynamicsModels, kinematics: ArmKinematics
) -> None:
    """Demonstrations of shapes the arm's estimator is not tuned on (the peg families of
    :mod:`fabco_demonstrators.families`, with motion-capture noise): the arm's controller
    makes every step, and the kinematic estimator lets none vibrate and gives weight 1 to
    >= 90 % of them."""
    demos = [d for name in FAMILIES[PEG_V0] for d in family(PEG_V0, name, 2, seed=100)]
    caps = kinematics.max_velocity[None]
    for poses in demos:
        rates = controller_joint_rates(PEG_V1, poses, 0.05)
        assert np.all(velocity_scale(rates, np.repeat(caps, len(poses), axis=0)) == 1.0)
    f_t = np.concatenate([r.f_t for r in arm_models.feasibility_many(demos)])
    assert np.all(haptic_pwm(f_t) == 0.0), np.sort(f_t)[:5]
    assert np.mean(step_weights(f_t)) >= 0.9


def test_online_equals_offline_on_the_arm(arm_models: DynamicsModels, arm_sets: dict) -> None:
    poses = arm_sets["joint_limit"][0].poses
    offline = arm_models.feasibility(poses)
    online = OnlineFeasibility(arm_models)
    steps = [s for s in (online.update(p) for p in poses) if s is not None]
    steps.append(online.finish())
    np.testing.assert_allclose([s.f_td for s in steps], offline.f_td, atol=1e-5)
    np.testing.assert_allclose([s.action for s in steps], offline.actions, atol=1e-4)


def test_a_dataset_is_labelled_as_each_sequence_alone(
    arm_models: DynamicsModels, arm_sets: dict
) -> None:
    sequences = [m.poses for motions in arm_sets.values() for m in motions[:2]]
    sequences.insert(3, np.zeros((0, 6)))
    together = arm_models.feasibility_many(sequences)
    for poses, result in zip(sequences, together, strict=True):
        alone = arm_models.feasibility(poses)
        np.testing.assert_allclose(result.f_td, alone.f_td, atol=1e-5)
        np.testing.assert_allclose(result.actions, alone.actions, atol=1e-4)


def test_lone_transitions_are_followed_from_the_home_posture(arm_models: DynamicsModels) -> None:
    held = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    away = held + [0.0, -0.6, 0.0, 0.0, 0.0, 0.0]  # 0.6 m further from the base: out of reach
    result = arm_models.transition_feasibility(
        np.stack([held, held]), np.stack([held, held]), np.stack([held, away])
    )
    assert result.f_t[0] > 0.7
    assert result.f_t[1] < 0.01


# ----------------------------------------------------------------------------- bad input
def test_bad_input_is_named_in_one_line(arm_models: DynamicsModels) -> None:
    poses = np.tile([0.0, 0.0, 0.1, 0.0, 0.0, 0.0], (5, 1))
    poses[2, 0] = np.nan
    with pytest.raises(ValueError, match=r"1 frame\(s\) hold NaN or inf, at frame indices \[2\]"):
        arm_models.feasibility(poses)
    far = np.tile([0.0, 0.0, 0.1, 0.0, 0.0, 0.0], (5, 1))
    far[3, 0] = 2.5
    with (
        pytest.warns(UserWarning, match="faster than"),
        pytest.raises(ValueError, match=r"beyond the arm's reach \(first at pose 3") as err,
    ):
        arm_models.feasibility(far)
    assert "\n" not in str(err.value)
    online = OnlineFeasibility(arm_models)
    with pytest.raises(ValueError, match="beyond the arm's reach"):
        online.update(far[3])


def test_one_frame_and_empty_sequences_are_defined(arm_models: DynamicsModels) -> None:
    one = arm_models.feasibility(np.array([[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]]))
    assert one.f_t.shape == (1,) and one.f_td.shape == (1, 6)
    assert one.f_t[0] > 0.7  # the arm holding a reachable pose
    empty = arm_models.feasibility(np.zeros((0, 6)))
    assert empty.f_t.shape == (0,)


# ----------------------------------------------------------------------------- the robot
def _with_robot(folder: Path, **changes: object) -> None:
    config = json.loads((folder / "config.json").read_text())
    config["robot"] = {**config["robot"], **changes}
    (folder / "config.json").write_text(json.dumps(config))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"mjcf_sha256": "0" * 64}, "robot model hash 000000000000"),
        ({"env": "fabco/PegInsertion-v0"}, "robot env 'fabco/PegInsertion-v0'"),
        ({"arm_limits": {"max_joint_velocity": [1.0] * 7}}, "robot arm_limits"),
    ],
)
def test_models_of_another_robot_are_refused_from_a_folder(
    arm_models: DynamicsModels, tmp_path: Path, changes: dict, message: str
) -> None:
    arm_models.save_pretrained(tmp_path)
    assert DynamicsModels.from_pretrained(tmp_path).robot == arm_models.robot
    _with_robot(tmp_path, **changes)
    with pytest.raises(ValueError, match="trained for another robot: " + message):
        load_model(DynamicsModels, tmp_path)
    with pytest.raises(ValueError, match="trained for another robot"):
        DynamicsModels.from_pretrained(tmp_path)


def test_models_of_another_robot_are_refused_from_the_hub_before_their_weights(
    arm_models: DynamicsModels, tmp_path: Path, hub_server: HubServer
) -> None:
    folder = tmp_path / "models"
    arm_models.save_pretrained(folder)
    _with_robot(folder, mjcf_sha256="f" * 64)
    api = HfApi(endpoint=hub_server.url)
    api.create_repo("fabco/arm-dynamics", exist_ok=True)
    api.upload_folder(repo_id="fabco/arm-dynamics", folder_path=folder)
    with pytest.raises(ValueError, match="trained for another robot: robot model hash ffff"):
        load_model(
            DynamicsModels,
            "fabco/arm-dynamics",
            endpoint=hub_server.url,
            cache_dir=tmp_path / "hf_home" / "hub",
        )
    fetched = {p.split("/resolve/", 1)[1] for _, p in hub_server.requests if "/resolve/" in p}
    assert not any("safetensors" in path for path in fetched)


# ----------------------------------------------------------------------------- active data
def test_active_robot_data_picks_where_the_ensemble_disagrees(arm_models: DynamicsModels) -> None:
    poses = reference_poses(PEG_V1, 0, 5)
    assert disagreement([arm_models, arm_models], poses) == 0.0
    rounds = active_robot_data(PEG_V1, [3, 5], pool=8, ensemble=2, epochs=2)
    assert [len(r.episodes) for r in rounds] == [3, 5]
    assert rounds[0].indices == [0, 1, 2]
    picked = rounds[1].indices[3:]
    assert len(set(picked)) == 2 and all(3 <= i < 8 for i in picked)
    # The recorded episode is the scored reference: the robot starts where it begins (or at
    # the task's start pose when the arm cannot reach that).
    for index, episode in zip(rounds[1].indices, rounds[1].episodes, strict=True):
        start = reference_poses(PEG_V1, 0, index)[0]
        assert np.allclose(episode.poses[0][3:], start[3:], atol=0.05) or np.allclose(
            episode.poses[0], task_spec(PEG_V1).env_class.initial_pose, atol=0.01
        )
