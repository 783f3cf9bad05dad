"""The arm's terms of the kinematic estimator, pure numpy: what a followed pose sequence asks
of the joints.

Given the configurations, residuals and Jacobians of a :class:`KinematicTrace`, the functions
here give the tool twists of the steps, the least-norm joint rates, the share of each step the
joint speed and acceleration limits allow (with the arm's self-motion taking over from a
joint at its cap), the part of each step the arm cannot make and the reach excess, and
:func:`kinematic_penalty` sums them into the arm's terms of ``-ln f_{t,d}``. The equations are
in :mod:`fabco_feasibility.arm_kinematics`, which follows the sequences and calls these.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabco_envs.arm import (
    joint_speed_caps,
)
from fabco_feasibility.arm_chain import (
    euler_matrices,
    rotation_vectors,
)
from fabco_feasibility.scores import pose_difference

ARM_SLACK = 0.2
"""Relative margin on the arm's speed and acceleration limits (Cartesian and joint): the v1
arm's joint servos overshoot the Cartesian speed limit in its own robot data (``docs/arm.md``,
"What falls short", gives the measured overshoot), so motion within this share of a limit is
the arm's own."""


REACH_TOLERANCE = (0.001, 0.01)
"""Pose residuals (m, rad) the IK may leave and still count as reached (the env's reset
accepts 1 mm; ``benchmarks/arm_reach.py`` 1 mm / 0.01 rad)."""


RATE_DAMPING = 1e-4
"""Damping ``mu`` of the least-norm joint rates (m, rad): tiny, so the rates near a
singularity grow as the controller's (damping 1e-6) do."""


_EYE6 = np.eye(6)


_MINOR_COLUMNS = np.array([[c for c in range(7) if c != k] for k in range(7)])
"""Row k: the Jacobian's columns without column k (its 6x6 minors)."""


_MINOR_SIGNS = np.where(np.arange(7) % 2, -1.0, 1.0)


@dataclass(frozen=True)
class KinematicTrace:
    """The arm following a pose sequence of T poses.

    Attributes:
        q: joint configurations (T, 7), rad.
        residual: ``p_t - FK(q_t)`` (T, 6), m and rad (angles wrapped).
        jacobian: the tool's world-frame Jacobian at ``q_t`` (T, 6, 7).
    """

    q: np.ndarray
    residual: np.ndarray
    jacobian: np.ndarray


# ----------------------------------------------------------------------------- pure maths
def sequence_ends(first: np.ndarray | None, length: int) -> tuple[np.ndarray, np.ndarray]:
    """``(first, last)`` (T,) bool: where each of the sequences laid end to end in T rows
    starts and ends, from ``first`` (None: one sequence)."""
    if first is None:
        first = np.zeros(length, dtype=bool)
        first[:1] = True
    return first, np.append(first[1:], True)


def pose_twists(
    poses: np.ndarray,
    dt: float,
    rotations: np.ndarray | None = None,
    first: np.ndarray | None = None,
) -> np.ndarray:
    """World-frame tool twists (T, 6) of the steps ``p_t -> p_{t+1}`` of ``poses`` (T, 6),
    the last pose held (``xi_{T-1} = 0``): ``(p_{t+1} - p_t) / dt`` and
    ``log(R_{t+1} R_t^T) / dt`` (rotation vector, rad/s); m/s and rad/s. ``rotations``
    (T, 3, 3): the poses' rotation matrices, if known (:func:`euler_matrices` otherwise);
    ``first`` (T,) bool: several sequences end to end, each starting where True."""
    poses = np.asarray(poses, dtype=float)
    rot = euler_matrices(poses[:, 3:]) if rotations is None else rotations
    twists = np.zeros(poses.shape)
    twists[:-1, :3] = poses[1:, :3] - poses[:-1, :3]
    twists[:-1, 3:] = rotation_vectors(rot[1:] @ np.swapaxes(rot[:-1], 1, 2))
    if first is not None:
        twists[sequence_ends(first, len(poses))[1]] = 0.0
    return twists / dt


def damped_least_squares(jacobian: np.ndarray, vectors: np.ndarray, damping: float) -> np.ndarray:
    """``J^T (J J^T + damping^2 I)^-1 v`` (T, 7) for Jacobians (T, 6, 7) and vectors (T, 6):
    the joint motion of least norm that makes the tool move by ``v`` (damped near a
    singularity); :func:`joint_rates` and the IK's steps."""
    transposed = np.swapaxes(jacobian, 1, 2)
    solved = np.linalg.solve(jacobian @ transposed + damping**2 * _EYE6, vectors[:, :, None])
    return (transposed @ solved)[:, :, 0]


def joint_rates(
    jacobian: np.ndarray, twists: np.ndarray, damping: float = RATE_DAMPING
) -> np.ndarray:
    """Least-norm joint velocities (T, 7) for tool twists (T, 6) at Jacobians (T, 6, 7):
    ``qdot = J^T (J J^T + mu^2 I)^-1 xi``."""
    return damped_least_squares(jacobian, twists, damping)


def velocity_scale(rates: np.ndarray, caps: np.ndarray, slack: float = ARM_SLACK) -> np.ndarray:
    """``min(1, min_i caps_i (1 + slack) / |rates_i|)`` (T,) for (T, 7) arrays: the largest
    share of each step the joints can make in one period at these rates, without the arm's
    self-motion (:func:`self_motion_scale` adds it)."""
    ratio = caps * (1.0 + slack) / np.maximum(np.abs(rates), 1e-12)
    return np.minimum(1.0, ratio.min(axis=1))


def null_directions(jacobian: np.ndarray) -> np.ndarray:
    """Unit vectors (T, 7) spanning the null space of full-rank Jacobians (T, 6, 7): the
    arm's self-motion ``J n = 0``, from the signed 6x6 minors ``n_k = (-1)^k det J_{-k}``
    (``J`` without column k); zero where ``J`` has lost rank (its minors all vanish)."""
    minors = np.linalg.det(np.swapaxes(jacobian[:, :, _MINOR_COLUMNS], 1, 2))
    signed = minors * _MINOR_SIGNS
    norm = np.linalg.norm(signed, axis=1, keepdims=True)
    scale = np.abs(jacobian).max(axis=(1, 2))[:, None] ** 6
    return np.where(norm > 1e-12 * scale, signed / np.maximum(norm, 1e-300), 0.0)


def self_motion_scale(
    rates: np.ndarray,
    jacobian: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The largest share of each step the joints allow when the arm's self-motion may take
    over from a joint at its cap, and the joint rates of the whole step that reach it.

    For least-norm rates ``a`` (T, 7) at Jacobians (T, 6, 7), their null directions ``n``
    (:func:`null_directions`) and per-joint rate bounds ``lower <= 0 <= upper`` (T, 7):

        s^v_t = max { s in [0, 1] : exists lambda, lower <= s a + lambda n <= upper }

    a linear programme in (s, lambda): for each pair of joints (i, j) the lower end of
    joint i's interval of lambda must stay below the upper end of joint j's, each a bound
    ``s <= ...`` (``s = 0`` is always feasible). The rates returned are
    ``a + (lambda* / s) n`` with ``lambda*`` the shift nearest 0 at ``s = s^v_t`` (the least
    joint motion, since ``a`` is orthogonal to ``n``): ``a`` itself wherever it fits. With
    ``n = 0`` this is ``min(1, min_i upper_i / a_i or lower_i / a_i)``, the share without
    self-motion. Returns ``(s^v (T,), rates (T, 7))``.
    """
    scale = velocity_scale(rates, np.where(rates > 0, upper, -lower), slack=0.0)
    rates = rates.copy()
    rows = np.flatnonzero(scale < 1.0)
    if not rows.size:
        return scale, rates
    a, n, lo, hi = rates[rows], null_directions(jacobian[rows]), lower[rows], upper[rows]
    moving = np.abs(n) > 1e-9
    safe = np.where(moving, n, 1.0)
    # lambda in [p_i + c_i s, r_i + c_i s] for a joint the self-motion moves (c = -a / n).
    c = -a / safe
    p = np.where(n > 0, lo, hi) / safe
    r = np.where(n > 0, hi, lo) / safe
    # A joint the self-motion does not move bounds s by itself.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        alone = np.where(a > 0, hi / a, np.where(a < 0, lo / a, np.inf))
    alone = np.where(moving, np.inf, alone).min(axis=1)
    # Pairs (i, j): p_i + c_i s <= r_j + c_j s, so s <= (r_j - p_i) / (c_i - c_j) if c_i > c_j.
    slope = c[:, :, None] - c[:, None, :]
    room = r[:, None, :] - p[:, :, None]
    pair = moving[:, :, None] & moving[:, None, :] & (slope > 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bound = np.where(pair, np.maximum(room, 0.0) / np.where(pair, slope, 1.0), np.inf)
    s = np.minimum(1.0, np.minimum(alone, bound.min(axis=(1, 2))))
    low = np.where(moving, p + c * s[:, None], -np.inf).max(axis=1)
    high = np.where(moving, r + c * s[:, None], np.inf).min(axis=1)
    shift = np.clip(0.0, low, np.maximum(low, high))
    scale[rows] = s
    rates[rows] = a + np.where(s > 0, shift / np.maximum(s, 1e-300), 0.0)[:, None] * n
    return scale, rates


def rate_bounds(
    q: np.ndarray,
    joint_range: np.ndarray,
    max_velocity: np.ndarray,
    margin: float,
    dt: float,
    slack: float = ARM_SLACK,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint rate bounds ``(lower, upper)`` (T, 7) (rad/s) at configurations ``q``
    (T, 7): :func:`fabco_envs.arm.joint_speed_caps` away from each end of the range, grown
    by ``slack``."""
    ones = np.ones_like(q)
    grow = 1.0 + slack
    upper = joint_speed_caps(q, ones, joint_range, max_velocity, margin, dt) * grow
    lower = -joint_speed_caps(q, -ones, joint_range, max_velocity, margin, dt) * grow
    return lower, upper


def _previous(values: np.ndarray, first: np.ndarray | None) -> np.ndarray:
    """``values`` shifted one row down, zero (at rest) before each sequence's first row."""
    before = np.concatenate([np.zeros((1, values.shape[1])), values[:-1]])
    if first is not None:
        before[first] = 0.0
    return before


def acceleration_scale(
    rates: np.ndarray,
    max_accel: np.ndarray,
    dt: float,
    slack: float = ARM_SLACK,
    first: np.ndarray | None = None,
) -> np.ndarray:
    """``s^a_t = min(1, min_i amax_i dt (1 + slack) / |qdot_t,i - qdot_{t-1},i|)`` (T,),
    the joints at rest before the first step (``qdot_{-1} = 0``; ``first``: of each
    sequence, as for :func:`pose_twists`)."""
    change = rates - _previous(rates, first)
    ratio = np.asarray(max_accel) * dt * (1.0 + slack) / np.maximum(np.abs(change), 1e-12)
    return np.minimum(1.0, ratio.min(axis=1))


def unmade_step(
    steps: np.ndarray,
    s_velocity: np.ndarray,
    s_accel: np.ndarray,
    first: np.ndarray | None = None,
) -> np.ndarray:
    """``u_{t,d} = (1 - s^v_t)|Delta p_{t,d}| + (1 - s^a_t)|Delta p_{t,d} - Delta p_{t-1,d}|``
    (T, 6), m and rad per step, for pose steps ``Delta p`` (T, 6) (wrapped; at rest before
    the first, of each sequence with ``first``, as for :func:`pose_twists`)."""
    change = steps - _previous(steps, first)
    return (1.0 - s_velocity)[:, None] * np.abs(steps) + (1.0 - s_accel)[:, None] * np.abs(change)


def reach_excess_pose(
    residual: np.ndarray, tolerance: tuple[float, float] = REACH_TOLERANCE
) -> np.ndarray:
    """``rho_d = max(0, |residual_d| - tol_d)`` (T, 6) for IK residuals (T, 6) (m, rad)."""
    tol = np.repeat(np.asarray(tolerance, dtype=float), 3)
    return np.maximum(0.0, np.abs(residual) - tol)


def kinematic_penalty(
    poses: np.ndarray,
    trace: KinematicTrace,
    joint_range: np.ndarray,
    max_velocity: np.ndarray,
    max_accel: np.ndarray,
    margin: float,
    dt: float,
    sigma_limit: tuple[float, float],
    sigma_reach: tuple[float, float],
    slack: float = ARM_SLACK,
    rotations: np.ndarray | None = None,
    first: np.ndarray | None = None,
) -> np.ndarray:
    """The arm's terms of ``-ln f_{t,d}`` (T, 6): ``u_{t,d}/sigma_limit + rho_{t,d}/sigma_reach``
    for the T steps of ``poses`` (T, 6) followed by ``trace`` (module docstring); rad, m.
    ``rotations`` (T, 3, 3): the poses' rotation matrices, if known; ``first`` (T,) bool:
    several sequences (and their traces) end to end, each starting where True."""
    poses = np.asarray(poses, dtype=float)
    # Each pose's next one (and its residual); the last of each sequence is its own next.
    nxt = np.concatenate([poses[1:], poses[-1:]])
    residual_next = np.concatenate([trace.residual[1:], trace.residual[-1:]])
    if first is not None:
        last = sequence_ends(first, len(poses))[1]
        nxt[last], residual_next[last] = poses[last], trace.residual[last]
    steps = pose_difference(nxt, poses)
    rates = joint_rates(trace.jacobian, pose_twists(poses, dt, rotations, first))
    caps = joint_speed_caps(trace.q, rates, joint_range, max_velocity, margin, dt)
    s_velocity = velocity_scale(rates, caps, slack)
    # Where a cap binds, the arm's self-motion may take over (the same share elsewhere).
    capped = np.flatnonzero(s_velocity < 1.0)
    if capped.size:
        bounds = rate_bounds(trace.q[capped], joint_range, max_velocity, margin, dt, slack)
        s_velocity[capped], rates[capped] = self_motion_scale(
            rates[capped], trace.jacobian[capped], *bounds
        )
    unmade = unmade_step(
        steps, s_velocity, acceleration_scale(rates, max_accel, dt, slack, first), first
    )
    return unmade / np.repeat(sigma_limit, 3) + reach_excess_pose(residual_next) / np.repeat(
        sigma_reach, 3
    )
