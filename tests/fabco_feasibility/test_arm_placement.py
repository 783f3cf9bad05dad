"""The estimator places the arm at a demonstration's first pose as the v1 env does: mink's
Lie-group maths, the joint-limit QP, and the configuration the env's reset gives."""

from __future__ import annotations

import mink
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fabco_demonstrators.scripted import scripted_demonstrations
from fabco_envs.robot_episodes import make_robot_env, robot_data_episodes
from fabco_feasibility.arm_chain import euler_matrices
from fabco_feasibility.arm_kinematics import ArmKinematics
from fabco_feasibility.arm_placement import (
    MINK_BELOW,
    box_qp,
    se3_left_jacobian_inverse,
    se3_log,
)

TASKS = ("fabco/PegInsertionArm-v0", "fabco/CircleTracingArm-v0")
# Angles from 0 (the series) through small to near a half turn.
angles = st.one_of(st.floats(-1e-5, 1e-5), st.floats(-3.0, 3.0))


@pytest.fixture(scope="module", params=TASKS)
def arm(request: pytest.FixtureRequest) -> tuple[str, ArmKinematics]:
    return request.param, ArmKinematics(request.param)


def _transform(values: np.ndarray) -> mink.SE3:
    return mink.SE3.from_rotation_and_translation(mink.SO3.exp(values[3:]), values[:3])


@given(arrays(np.float64, (6, 6), elements=angles))
@settings(max_examples=40, deadline=None)
def test_se3_log_and_jacobian_are_minks(values: np.ndarray) -> None:
    transforms = [_transform(row) for row in values]
    rotation = np.array([t.rotation().as_matrix() for t in transforms])
    translation = np.array([t.translation() for t in transforms])
    logs = se3_log(rotation, translation)
    np.testing.assert_allclose(logs, [t.log() for t in transforms], atol=1e-9)
    # Just above mink's epsilon its closed forms lose digits to cancellation (~1e-6 relative).
    np.testing.assert_allclose(
        se3_left_jacobian_inverse(logs),
        [mink.SE3.ljacinv(tangent) for tangent in logs],
        rtol=1e-5,
        atol=1e-6,
    )


@given(
    arrays(np.float64, (5, 7, 7), elements=st.floats(-2.0, 2.0)),
    arrays(np.float64, (5, 7), elements=st.floats(-5.0, 5.0)),
    arrays(np.float64, (5, 7), elements=st.floats(0.0, 1.0)),  # 0: a joint at its range's end
)
@settings(max_examples=60, deadline=None)
def test_box_qp_meets_the_optimality_conditions(
    factors: np.ndarray, gradient: np.ndarray, room: np.ndarray
) -> None:
    hessian = factors @ np.swapaxes(factors, 1, 2) + 0.1 * np.eye(7)
    lower, upper = -room, room[:, ::-1]
    x, converged = box_qp(hessian, gradient, lower, upper)
    slope = np.einsum("bij,bj->bi", hessian, x) + gradient
    tol = 1e-8
    for i in np.flatnonzero(converged):
        assert (x[i] >= lower[i] - tol).all() and (x[i] <= upper[i] + tol).all()
        free = (x[i] > lower[i] + tol) & (x[i] < upper[i] - tol)
        np.testing.assert_allclose(slope[i][free], 0.0, atol=1e-7)
        span = upper[i] - lower[i] > tol  # a variable held at lower = upper has any slope
        assert (slope[i][np.isclose(x[i], lower[i], atol=tol) & span] >= -1e-7).all()
        assert (slope[i][np.isclose(x[i], upper[i], atol=tol) & span] <= 1e-7).all()
    assert converged.mean() >= 0.8


def test_batched_placement_is_the_envs(arm: tuple[str, ArmKinematics]) -> None:
    task, kinematics = arm
    starts = [d[0] for d in scripted_demonstrations(task, 6)]
    starts += [e.poses[0] for e in robot_data_episodes(task, 4, seed=1000)]
    rng = np.random.default_rng(0)
    centre = np.asarray(starts[0])
    starts += [
        centre + np.concatenate([rng.uniform(-0.15, 0.15, 3), rng.uniform(-0.6, 0.6, 3)])
        for _ in range(6)
    ]
    poses = np.array(starts)
    assert len(poses) >= MINK_BELOW  # the numpy path
    q, reached = kinematics.place(poses, euler_matrices(poses[:, 3:]))
    minks = [kinematics._placer.solve_pose(kinematics.data, p, kinematics.home)[0] for p in poses]
    # The same arithmetic as mink's; the margin leaves room for daqp's tolerance where limits
    # bind.
    np.testing.assert_allclose(q, minks, atol=1e-4)
    np.testing.assert_allclose(reached.position, kinematics.forward_kinematics(q).position)


def test_the_follower_starts_where_the_envs_reset_puts_the_arm(
    arm: tuple[str, ArmKinematics],
) -> None:
    task, kinematics = arm
    env = make_robot_env(task)
    try:
        for index, episode in enumerate(robot_data_episodes(task, 3, seed=7)):
            env.reset(seed=index, options={"initial_pose": episode.poses[0]})
            joints = env.unwrapped.joint_positions.copy()
            placed = kinematics.follow(episode.poses[:1]).q[0]
            np.testing.assert_allclose(placed, joints, atol=1e-3)
    finally:
        env.close()
