"""FABCO feasibility math: pose-level and overall feasibility, haptic PWM, training weights."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fabco_envs.robot import RobotLimits, euler_rate_matrix
from fabco_feasibility.robot_prior import project_onto_limits
from fabco_feasibility.scores import (
    DEFAULT_GAMMA,
    DEFAULT_KAPPA,
    DEFAULT_TAU,
    SIGMA_ERROR_FLOOR,
    calibrate_sigma_f,
    check_finite_poses,
    episode_weight,
    haptic_pwm,
    longest_zero_run,
    overall_feasibility,
    pose_difference,
    pose_feasibility,
    step_weights,
    training_weights,
    wrap_angle,
)

SETTINGS = settings(max_examples=60, deadline=None)
finite = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
unit = st.floats(0.0, 1.0, allow_nan=False)


def test_paper_defaults() -> None:
    assert (DEFAULT_TAU, DEFAULT_KAPPA, DEFAULT_GAMMA) == (0.7, 0.7, 10)


# --- angles and pose differences -------------------------------------------------------------


@SETTINGS
@given(arrays(np.float64, st.integers(1, 20), elements=finite))
def test_wrap_angle_range_and_equivalence(x: np.ndarray) -> None:
    w = wrap_angle(x)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(x), atol=1e-9)
    np.testing.assert_allclose(np.sin(w), np.sin(x), atol=1e-9)


def test_wrap_angle_boundaries() -> None:
    assert wrap_angle(np.pi) == np.pi
    assert wrap_angle(-np.pi) == np.pi
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(-1e-20) > -np.pi
    np.testing.assert_allclose(wrap_angle(3 * np.pi / 2), -np.pi / 2)


@SETTINGS
@given(arrays(np.float64, st.integers(1, 20), elements=st.floats(-1e3, 1e3)))
def test_wrap_angle_is_exact_and_one_function_for_floats_and_arrays(x: np.ndarray) -> None:
    w = wrap_angle(x)
    # the env wraps Python floats one at a time: same result, bit for bit
    assert [wrap_angle(float(v)) for v in x] == w.tolist()
    # angles already in range come back unchanged, and wrapping is idempotent
    assert wrap_angle(w).tolist() == w.tolist()
    # x - w is a whole number of turns
    turns = (x - w) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)


def test_wrap_angle_keeps_small_angles() -> None:
    small = np.array([1e-20, -1e-20, 1e-9, 0.3, -3.0])
    assert wrap_angle(small).tolist() == small.tolist()
    assert wrap_angle(float(-np.pi)) == wrap_angle(np.array(-np.pi)) == np.pi


def test_pose_difference_wraps_angles_only() -> None:
    a = np.array([7.0, 0.0, 0.0, 2 * np.pi - 0.01, 0.0, -np.pi + 0.02])
    b = np.array([0.0, 0.0, 0.0, 0.0, 0.0, np.pi - 0.02])
    d = pose_difference(a, b)
    np.testing.assert_allclose(d, [7.0, 0.0, 0.0, -0.01, 0.0, 0.04], atol=1e-12)


def test_pose_difference_rejects_wrong_width() -> None:
    with pytest.raises(ValueError, match="a"):
        pose_difference(np.zeros(5), np.zeros(6))


@SETTINGS
@given(
    arrays(np.float64, (4, 6), elements=st.floats(-10.0, 10.0)),
    arrays(np.float64, (4, 6), elements=st.floats(-10.0, 10.0)),
)
def test_pose_difference_is_the_plain_difference_with_its_angles_wrapped(
    a: np.ndarray, b: np.ndarray
) -> None:
    d = pose_difference(a, b)
    assert d[:, :3].tolist() == (a - b)[:, :3].tolist()
    assert d[:, 3:].tolist() == wrap_angle(a - b)[:, 3:].tolist()
    # differences already in range are returned as they are, whatever the batch holds
    assert pose_difference(a[:1], b[:1]).tolist() == d[:1].tolist()


# --- pose-level feasibility ------------------------------------------------------------------


def _poses_with_error(err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    observed = np.zeros((len(err), 6))
    return observed + err, observed


def test_pose_feasibility_hand_values() -> None:
    pred = np.array([[0.0, 0.01, 0.0, 0.0, 0.0, 0.0]])
    obs = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.2]])
    f = pose_feasibility(pred, obs, sigma_f=0.01)
    np.testing.assert_allclose(f, [[1.0, math.exp(-1), 1.0, 1.0, 1.0, math.exp(-20)]])


@SETTINGS
@given(
    arrays(np.float64, (4, 6), elements=st.floats(-3.0, 3.0)),
    st.floats(1e-3, 10.0),
)
def test_pose_feasibility_in_unit_interval(err: np.ndarray, sigma: float) -> None:
    f = pose_feasibility(*_poses_with_error(err), sigma_f=sigma)
    assert f.shape == (4, 6)
    assert np.all((f >= 0.0) & (f <= 1.0))


@SETTINGS
@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.floats(1e-3, 1.0))
def test_pose_feasibility_decreases_with_error(e1: float, e2: float, sigma: float) -> None:
    lo, hi = sorted((e1, e2))
    err = np.array([[lo] * 6, [hi] * 6])
    f = pose_feasibility(*_poses_with_error(err), sigma_f=sigma)
    assert np.all(f[0] >= f[1])


def test_pose_feasibility_per_component_sigma() -> None:
    sigma = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
    err = np.array([[0.01, 0.02, 0.0, 0.1, 0.2, 0.0]])
    f = pose_feasibility(*_poses_with_error(err), sigma_f=sigma)
    np.testing.assert_allclose(f, [[math.exp(-1), math.exp(-2), 1, math.exp(-1), math.exp(-2), 1]])


def test_pose_feasibility_angle_wrap() -> None:
    pred = np.array([[0.0, 0.0, 0.0, 2 * np.pi - 0.01, -np.pi + 0.005, 0.0]])
    obs = np.array([[0.0, 0.0, 0.0, 0.0, np.pi - 0.005, 0.0]])
    f = pose_feasibility(pred, obs, sigma_f=0.01)
    np.testing.assert_allclose(f[0, 3:5], [math.exp(-1), math.exp(-1)])


def test_pose_feasibility_single_pose() -> None:
    assert pose_feasibility(np.zeros(6), np.zeros(6), 0.1).shape == (6,)


@pytest.mark.parametrize(
    "sigma",
    [0.0, -0.1, np.nan, np.inf, [0.1, 0.1, 0.0, 0.1, 0.1, 0.1], [0.1, np.nan, 1, 1, 1, 1], [0.1]],
)
def test_pose_feasibility_bad_sigma(sigma: object) -> None:
    with pytest.raises(ValueError, match="sigma_f"):
        pose_feasibility(np.zeros((2, 6)), np.zeros((2, 6)), sigma_f=sigma)


def test_pose_feasibility_rejects_nonfinite_and_mismatch() -> None:
    pred = np.zeros((4, 6))
    pred[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"predicted_next.*\[2\]"):
        pose_feasibility(pred, np.zeros((4, 6)), 0.1)
    with pytest.raises(ValueError, match="shape"):
        pose_feasibility(np.zeros((4, 6)), np.zeros((3, 6)), 0.1)


def test_check_finite_poses_names_frames() -> None:
    poses = np.zeros((20, 6))
    bad = [1, 4, 5, 9, 12, 17]
    poses[bad, 0] = np.inf
    poses[4, 3] = np.nan
    with pytest.raises(ValueError, match=r"6 frame\(s\).*\[1, 4, 5, 9, 12, \.\.\.\]"):
        check_finite_poses(poses)
    with pytest.raises(ValueError, match="shape"):
        check_finite_poses(np.zeros((3, 5)))
    out = check_finite_poses([[0, 1, 2, 3, 4, 5]])
    assert out.dtype == np.float64 and out.shape == (1, 6)


# --- overall feasibility -----------------------------------------------------------------------


def test_overall_min_vs_mean() -> None:
    f_td = np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 0.1], [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]])
    np.testing.assert_allclose(overall_feasibility(f_td, "mean"), [5.1 / 6, 0.5])
    np.testing.assert_allclose(overall_feasibility(f_td, "min"), [0.1, 0.5])
    np.testing.assert_allclose(overall_feasibility(f_td), [0.1, 0.5])  # default is min


def test_one_failing_axis_caught_by_min_only() -> None:
    f_td = np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 0.0]])
    assert step_weights(overall_feasibility(f_td, "min"))[0] == 0.0
    assert step_weights(overall_feasibility(f_td, "mean"))[0] == 1.0


@SETTINGS
@given(arrays(np.float64, (5, 6), elements=unit))
def test_overall_bounds(f_td: np.ndarray) -> None:
    lo, mean = overall_feasibility(f_td, "min"), overall_feasibility(f_td, "mean")
    assert np.all(lo <= mean + 1e-12)
    assert np.all((lo >= 0) & (mean <= 1 + 1e-12))


def test_overall_bad_input() -> None:
    with pytest.raises(ValueError, match="aggregation"):
        overall_feasibility(np.ones((2, 6)), "median")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="f_td"):
        overall_feasibility(np.ones((2, 5)))
    with pytest.raises(ValueError, match="f_td"):
        overall_feasibility(np.full((2, 6), 1.5))


# --- haptic feedback ---------------------------------------------------------------------------


def test_haptic_threshold_boundaries() -> None:
    tau = 0.75  # exactly representable, as is 1 - 0.25
    just_below = np.nextafter(tau, 0.0)
    f_above = 1.0 - just_below  # exact (Sterbenz), so 1 - f_above == just_below < tau
    s = haptic_pwm(np.array([0.0, 0.25, f_above, 1.0]), tau=tau)
    np.testing.assert_array_equal(s, [1.0, 0.75, 0.0, 0.0])


def test_haptic_default_tau() -> None:
    np.testing.assert_allclose(haptic_pwm(np.array([0.2, 0.29, 0.31, 0.9])), [0.8, 0.71, 0.0, 0.0])


def test_haptic_tau_extremes() -> None:
    f = np.array([0.0, 0.4, 1.0])
    np.testing.assert_allclose(haptic_pwm(f, tau=0.0), [1.0, 0.6, 0.0])
    np.testing.assert_allclose(haptic_pwm(f, tau=1.0), [1.0, 0.0, 0.0])


@SETTINGS
@given(arrays(np.float64, st.integers(0, 10), elements=unit), unit)
def test_haptic_range(f: np.ndarray, tau: float) -> None:
    s = haptic_pwm(f, tau)
    assert s.shape == f.shape
    assert np.all((s == 0.0) | ((s >= tau) & (s <= 1.0)))


@pytest.mark.parametrize("tau", [-0.01, 1.01, np.nan])
def test_haptic_bad_tau(tau: float) -> None:
    with pytest.raises(ValueError, match="tau"):
        haptic_pwm(np.array([0.5]), tau=tau)


# --- training weights --------------------------------------------------------------------------


def test_step_weights_threshold() -> None:
    f = np.array([0.0, 0.69, 0.7, 0.71, 1.0])
    np.testing.assert_array_equal(step_weights(f), [0.0, 0.0, 1.0, 1.0, 1.0])
    assert step_weights(f).dtype == np.float64


@pytest.mark.parametrize("kappa", [-0.1, 1.1, np.nan])
def test_bad_kappa(kappa: float) -> None:
    with pytest.raises(ValueError, match="kappa"):
        step_weights(np.array([0.5]), kappa=kappa)
    with pytest.raises(ValueError, match="kappa"):
        training_weights(np.array([0.5]), kappa=kappa)


@pytest.mark.parametrize("gamma", [0, -3, 2.5, 10.0, True, "10"])
def test_bad_gamma(gamma: object) -> None:
    with pytest.raises(ValueError, match="gamma"):
        episode_weight(np.ones(3), gamma=gamma)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="gamma"):
        training_weights(np.ones(3), gamma=gamma)  # type: ignore[arg-type]


def test_feasibility_values_validated() -> None:
    for bad in (np.array([np.nan]), np.array([1.5]), np.array([-0.1])):
        with pytest.raises(ValueError, match="f_t"):
            step_weights(bad)
        with pytest.raises(ValueError, match="f_t"):
            haptic_pwm(bad)


@pytest.mark.parametrize(
    ("e", "run"),
    [([], 0), ([1, 1], 0), ([0], 1), ([1, 0, 0, 1, 0], 2), ([0, 0, 0], 3), ([1, 0, 1, 0, 0], 2)],
)
def test_longest_zero_run_cases(e: list[int], run: int) -> None:
    assert longest_zero_run(np.array(e, dtype=float)) == run


@SETTINGS
@given(st.lists(st.sampled_from([0.0, 1.0]), max_size=40))
def test_longest_zero_run_matches_naive(e: list[float]) -> None:
    best = cur = 0
    for v in e:
        cur = cur + 1 if v == 0.0 else 0
        best = max(best, cur)
    assert longest_zero_run(np.array(e)) == best


def test_longest_zero_run_rejects_non_binary() -> None:
    with pytest.raises(ValueError, match="e"):
        longest_zero_run(np.array([0.0, 0.5]))
    with pytest.raises(ValueError, match="e"):
        longest_zero_run(np.zeros((2, 2)))


@pytest.mark.parametrize("gamma", [1, 2, 10])
@pytest.mark.parametrize("where", ["start", "middle", "end"])
def test_episode_weight_run_lengths(gamma: int, where: str) -> None:
    for run in sorted({0, 1, gamma - 1, gamma, gamma + 1}):
        ones = np.ones(5)
        zeros = np.zeros(run)
        parts = {
            "start": (zeros, ones),
            "middle": (ones, zeros, ones),
            "end": (ones, zeros),
        }[where]
        e = np.concatenate(parts)
        expected = 0.0 if run >= gamma else 1.0
        assert episode_weight(e, gamma) == expected, (run, gamma, where)


def test_episode_weight_counts_consecutive_zeros_only() -> None:
    e = np.tile([0.0] * 9 + [1.0], 5)  # 45 zeros in all, never 10 in a row
    assert episode_weight(e) == 1.0
    assert episode_weight(np.concatenate([e, np.zeros(10)])) == 0.0


def test_empty_episode() -> None:
    assert episode_weight(np.zeros(0)) == 0.0
    w = training_weights(np.zeros(0))
    assert w.shape == (0,) and w.dtype == np.float64


def test_training_weights_product() -> None:
    f = np.array([0.9, 0.5, 0.8, 0.2, 0.2, 0.95])
    np.testing.assert_array_equal(training_weights(f, gamma=3), [1, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(training_weights(f, gamma=2), np.zeros(6))
    with pytest.raises(ValueError, match="f_t"):
        training_weights(np.ones((2, 3)))


@SETTINGS
@given(arrays(np.float64, st.integers(0, 30), elements=unit), unit, st.integers(1, 12))
def test_training_weights_properties(f: np.ndarray, kappa: float, gamma: int) -> None:
    w = training_weights(f, kappa, gamma)
    e = step_weights(f, kappa)
    assert w.shape == f.shape
    assert np.all((w == 0.0) | (w == 1.0))
    assert np.array_equal(w, e) or not w.any()


# --- calibration -------------------------------------------------------------------------------


def test_calibrate_sigma_f_hits_target() -> None:
    rng = np.random.default_rng(0)
    scales = np.array([1e-3, 2e-3, 5e-4, 1e-2, 2e-2, 5e-3])
    errors = np.abs(rng.normal(size=(2000, 6))) * scales
    sigma = calibrate_sigma_f(errors, target=0.9, quantile=0.9)
    assert sigma.shape == (6,)
    q = np.quantile(errors, 0.9, axis=0)
    f = pose_feasibility(*_poses_with_error(q[None, :]), sigma_f=sigma)
    np.testing.assert_allclose(f, 0.9)
    f_all = pose_feasibility(*_poses_with_error(errors), sigma_f=sigma)
    np.testing.assert_allclose((f_all >= 0.9 - 1e-12).mean(axis=0), 0.9, atol=0.01)


def test_calibrate_sigma_f_signs_and_floor() -> None:
    errors = np.zeros((10, 6))
    errors[:, 0] = -0.01  # signed differences: magnitude is used
    sigma = calibrate_sigma_f(errors, target=0.5, quantile=0.5)
    np.testing.assert_allclose(sigma[0], 0.01 / math.log(2))
    np.testing.assert_allclose(sigma[1:], SIGMA_ERROR_FLOOR / math.log(2))
    pose_feasibility(np.zeros(6), np.zeros(6), sigma)  # a valid sigma_f


def test_calibrate_sigma_f_bad_input() -> None:
    with pytest.raises(ValueError, match="target"):
        calibrate_sigma_f(np.ones((3, 6)), target=1.0)
    with pytest.raises(ValueError, match="quantile"):
        calibrate_sigma_f(np.ones((3, 6)), quantile=1.5)
    with pytest.raises(ValueError, match="errors"):
        calibrate_sigma_f(np.ones((0, 6)))
    with pytest.raises(ValueError, match="errors"):
        calibrate_sigma_f(np.ones((3, 5)))
    with pytest.raises(ValueError, match="errors"):
        calibrate_sigma_f(np.full((3, 6), np.nan))


# --- the robot prior's projection onto the speed and acceleration limits -----------------------

_LIMITS = RobotLimits()
_DT, _SLACK = 0.05, 0.05


def _world(poses: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Steps (T, 6) as world-frame (linear, angular) displacements (T, 2, 3)."""
    angular = np.stack(
        [euler_rate_matrix(e) @ d for e, d in zip(poses[:, 3:], steps[:, 3:], strict=True)]
    )
    return np.stack([steps[:, :3], angular], axis=1)


_caps = st.floats(0.0, 2.0)  # share of a limit


@SETTINGS
@given(
    arrays(np.float64, (5, 6), elements=st.floats(-1.0, 1.0)),
    arrays(np.float64, (5, 6), elements=st.floats(-1.0, 1.0)),
    arrays(np.float64, (5, 6), elements=st.floats(-1.0, 1.0)),
    _caps,
    _caps,
)
def test_projection_keeps_steps_the_robot_can_make_and_holds_its_speed_elsewhere(
    poses: np.ndarray, prev: np.ndarray, pred: np.ndarray, speed_share: float, turn_share: float
) -> None:
    speed = np.array([_LIMITS.max_linear_speed, _LIMITS.max_angular_speed]) * _DT
    # steps up to twice the speed limit, the previous one at the speed share of it
    prev = prev * np.repeat(speed * speed_share / np.sqrt(3), 3)
    pred = pred * np.repeat(speed * turn_share / np.sqrt(3), 3)
    allowed = project_onto_limits(poses, prev, pred, _LIMITS, _DT, _SLACK)
    caps = speed * (1 + _SLACK)
    accel = np.array([_LIMITS.max_linear_accel, _LIMITS.max_angular_accel]) * _DT**2
    world_pred, world_prev = _world(poses, pred), _world(poses, prev)
    # a part (linear, angular) of a step within its speed and acceleration caps is kept as it is
    fits = (np.linalg.norm(world_pred, axis=2) <= caps * (1 - 1e-9)) & (
        np.linalg.norm(world_pred - world_prev, axis=2) <= accel * (1 + _SLACK) * (1 - 1e-9)
    )
    for part, columns in ((0, slice(0, 3)), (1, slice(3, 6))):
        kept = fits[:, part]
        assert allowed[kept, columns].tolist() == pred[kept, columns].tolist()
    world = _world(poses, allowed)
    norms = np.linalg.norm(world, axis=2)
    assert (norms <= caps * (1 + 1e-9)).all()
    # where the speed cap leaves the step alone, the change from the previous one is capped
    inside = norms < caps * (1 - 1e-9)
    change = np.linalg.norm(world - world_prev, axis=2)
    assert (
        change[inside] <= np.broadcast_to(accel * (1 + _SLACK), change.shape)[inside] * (1 + 1e-9)
    ).all()
