"""Trajectory metrics: Hausdorff distance, exact DTW, path length (pure numpy/scipy).

Paths are point sequences (N, d), typically tool-centre-point positions (N, 3) in metres; a
1-D array (N,) is read as N scalar points. Angles are not Euclidean: pass positions only.
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

__all__ = ["dtw_distance", "hausdorff_distance", "path_length"]


def _as_points(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name}: expected points of shape (N, d), got {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name}: empty point set, shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: holds NaN or inf")
    return arr


def _as_point_pair(a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a, b = _as_points(a, "a"), _as_points(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"a and b differ in dimension: {a.shape[1]} vs {b.shape[1]}")
    return a, b


def hausdorff_distance(a: ArrayLike, b: ArrayLike) -> float:
    """Symmetric Hausdorff distance between point sets a (N, d) and b (M, d), in their unit.

    ``max(max_i min_j |a_i - b_j|, max_j min_i |a_i - b_j|)`` (Euclidean), exact, via k-d trees.
    """
    a, b = _as_point_pair(a, b)
    a_to_b = cKDTree(b).query(a)[0].max()
    b_to_a = cKDTree(a).query(b)[0].max()
    return float(max(a_to_b, b_to_a))


@overload
def dtw_distance(a: ArrayLike, b: ArrayLike, return_path: Literal[False] = ...) -> float: ...


@overload
def dtw_distance(
    a: ArrayLike, b: ArrayLike, return_path: Literal[True]
) -> tuple[float, NDArray[np.intp]]: ...


def dtw_distance(
    a: ArrayLike, b: ArrayLike, return_path: bool = False
) -> float | tuple[float, NDArray[np.intp]]:
    """Exact dynamic time warping distance between sequences a (N, d) and b (M, d).

    The sum of Euclidean local costs |a_i - b_j| along the cheapest monotone warping path from
    (0, 0) to (N-1, M-1) with steps (1, 0), (0, 1), (1, 1); not normalised by path length.
    O(N * M) time and memory; the dynamic programme runs one anti-diagonal at a time.

    With ``return_path=True`` also returns the path, shape (L, 2), rows (i, j) from (0, 0) to
    (N-1, M-1); ties prefer the diagonal step, then the step in a.
    """
    a, b = _as_point_pair(a, b)
    n, m = a.shape[0], b.shape[0]
    cost = cdist(a, b)
    # acc[i + 1, j + 1] = cheapest cumulative cost ending at (i, j); border row/column = inf.
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for s in range(2, n + m + 1):  # s = (i + 1) + (j + 1) on the padded grid
        i = np.arange(max(1, s - m), min(n, s - 1) + 1)
        j = s - i
        best_prev = np.minimum(np.minimum(acc[i - 1, j], acc[i, j - 1]), acc[i - 1, j - 1])
        acc[i, j] = cost[i - 1, j - 1] + best_prev
    distance = float(acc[n, m])
    if not return_path:
        return distance
    path = [(n - 1, m - 1)]
    i, j = n, m
    while (i, j) != (1, 1):
        # Candidate predecessors in tie-break order: diagonal, up (in a), left (in b).
        candidates = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min(candidates, key=lambda ij: acc[ij])
        path.append((i - 1, j - 1))
    return distance, np.array(path[::-1], dtype=np.intp)


def path_length(points: ArrayLike) -> float:
    """Length of the polyline through points (N, d), N >= 1, in their unit (0.0 for N = 1)."""
    p = _as_points(points, "points")
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
