"""Trajectory metrics: Hausdorff distance, exact DTW, path length."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fabco_envs.metrics import dtw_distance, hausdorff_distance, path_length

SETTINGS = settings(max_examples=60, deadline=None)
coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


@st.composite
def point_pairs(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    d = draw(st.integers(1, 3))
    a = draw(arrays(np.float64, (draw(st.integers(1, 7)), d), elements=coord))
    b = draw(arrays(np.float64, (draw(st.integers(1, 7)), d), elements=coord))
    return a, b


def _naive_dtw(a: np.ndarray, b: np.ndarray) -> float:
    n, m = len(a), len(b)
    acc = [[math.inf] * (m + 1) for _ in range(n + 1)]
    acc[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = float(np.linalg.norm(a[i - 1] - b[j - 1]))
            acc[i][j] = c + min(acc[i - 1][j], acc[i][j - 1], acc[i - 1][j - 1])
    return acc[n][m]


def _brute_hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


# --- Hausdorff ---------------------------------------------------------------------------------


def test_hausdorff_hand_cases() -> None:
    assert hausdorff_distance([[0.0, 0.0]], [[3.0, 4.0]]) == 5.0
    # Directed distances differ (1 and 0); the symmetric one is their max.
    assert hausdorff_distance([[0.0], [1.0]], [[0.0]]) == 1.0
    assert hausdorff_distance([0.0, 1.0, 2.0], [2.0, 1.0, 0.0]) == 0.0


@SETTINGS
@given(point_pairs())
def test_hausdorff_symmetric_and_brute_force(pair: tuple[np.ndarray, np.ndarray]) -> None:
    a, b = pair
    h = hausdorff_distance(a, b)
    assert h == pytest.approx(hausdorff_distance(b, a), abs=1e-12)
    assert h == pytest.approx(_brute_hausdorff(a, b), abs=1e-9)
    assert hausdorff_distance(a, a) == 0.0


def test_bad_inputs() -> None:
    for fn in (hausdorff_distance, dtw_distance):
        with pytest.raises(ValueError, match="empty"):
            fn(np.zeros((0, 3)), np.zeros((2, 3)))
        with pytest.raises(ValueError, match="empty"):
            fn(np.zeros((2, 3)), np.zeros((0, 3)))
        with pytest.raises(ValueError, match="dimension"):
            fn(np.zeros((2, 3)), np.zeros((2, 2)))
        with pytest.raises(ValueError, match="NaN"):
            fn(np.array([[np.nan, 0.0]]), np.zeros((2, 2)))
        with pytest.raises(ValueError, match="shape"):
            fn(np.zeros((2, 2, 2)), np.zeros((2, 2)))


# --- DTW ---------------------------------------------------------------------------------------


def test_dtw_hand_cases() -> None:
    assert dtw_distance([0.0, 1.0, 2.0], [0.0, 1.0, 1.0, 2.0]) == 0.0
    assert dtw_distance([0.0], [1.0, 2.0]) == 3.0
    assert dtw_distance([[0.0, 0.0], [1.0, 1.0]], [[0.0, 0.0]]) == pytest.approx(math.sqrt(2))
    # a = [0, 2], b = [1]: both points of a must match b's only point: 1 + 1.
    assert dtw_distance([0.0, 2.0], [1.0]) == 2.0


def test_dtw_hand_path() -> None:
    d, path = dtw_distance([0.0, 1.0, 2.0], [0.0, 1.0, 1.0, 2.0], return_path=True)
    assert d == 0.0
    np.testing.assert_array_equal(path, [[0, 0], [1, 1], [1, 2], [2, 3]])


@SETTINGS
@given(point_pairs())
def test_dtw_matches_naive(pair: tuple[np.ndarray, np.ndarray]) -> None:
    a, b = pair
    d = dtw_distance(a, b)
    assert d == pytest.approx(_naive_dtw(a, b), rel=1e-12, abs=1e-12)
    assert d == pytest.approx(dtw_distance(b, a), rel=1e-12, abs=1e-12)


@SETTINGS
@given(point_pairs())
def test_dtw_path_is_valid_and_costs_the_distance(pair: tuple[np.ndarray, np.ndarray]) -> None:
    a, b = pair
    d, path = dtw_distance(a, b, return_path=True)
    assert path.shape[1] == 2
    assert tuple(path[0]) == (0, 0)
    assert tuple(path[-1]) == (len(a) - 1, len(b) - 1)
    steps = {tuple(s) for s in np.diff(path, axis=0)}
    assert steps <= {(1, 0), (0, 1), (1, 1)}
    cost = np.linalg.norm(a[path[:, 0]] - b[path[:, 1]], axis=1).sum()
    assert cost == pytest.approx(d, rel=1e-12, abs=1e-12)


def test_dtw_500_points() -> None:
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.normal(size=(500, 3)), axis=0)
    b = a[::2] + rng.normal(scale=0.01, size=(250, 3))
    d = dtw_distance(a, b)
    # Bounded by the cost of one valid path: a[2i] and a[2i + 1] both matched to b[i].
    bound = np.linalg.norm(a[::2] - b, axis=1).sum() + np.linalg.norm(a[1::2] - b, axis=1).sum()
    assert 0.0 < d <= bound + 1e-9


# --- path length -------------------------------------------------------------------------------


def test_path_length() -> None:
    assert path_length([[0.0, 0.0], [3.0, 4.0], [3.0, 0.0]]) == 9.0
    assert path_length([[1.0, 2.0, 3.0]]) == 0.0
    assert path_length([0.0, 1.0, -1.0]) == 3.0
    with pytest.raises(ValueError, match="empty"):
        path_length(np.zeros((0, 3)))
