"""The task workspace: the volume the robot is permitted to move its tool in.

One definition, used by the env (a robot episode ends when the tool leaves it,
``workspace_violation``) and by the feasibility estimators (a demonstrated pose past it is
infeasible, ``docs/estimator.md``), so that what the feedback tells a demonstrator and what
a policy meets in the env agree. The workspace is a box given by its corners ``low`` and
``high`` (3,) in m; its sides and its top bound it, its floor is the table top, which stops
the tool by contact (a tip pressed onto the table is not outside).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def outside_workspace(
    position: Sequence[float], low: Sequence[float], high: Sequence[float]
) -> bool:
    """Whether one tool position (3,) in m lies past the workspace's sides or top (plain
    floats: the env checks this several times per control step)."""
    return bool(
        position[0] < low[0]
        or position[1] < low[1]
        or position[0] > high[0]
        or position[1] > high[1]
        or position[2] > high[2]
    )


def workspace_excess(positions: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """How far (..., 3) in m each of ``positions`` (..., 3) lies past the workspace along x,
    y and z (0 inside; the floor is no bound): ``max(0, low_d - x_d, x_d - high_d)`` for x
    and y, ``max(0, z - high_z)`` for z. Positive exactly where :func:`outside_workspace`
    is true."""
    positions = np.asarray(positions, dtype=float)
    below = np.asarray(low, dtype=float) - positions
    below[..., 2] = 0.0
    return np.maximum(0.0, np.maximum(below, positions - np.asarray(high, dtype=float)))
