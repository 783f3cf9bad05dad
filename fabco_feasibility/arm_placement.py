"""Placing the arm at a demonstration's first pose as the v1 env places it, for many poses at
once.

The env puts the arm at a start pose with :meth:`fabco_envs.arm.ArmController.solve_pose`:
from its home posture, mink's QP on the tool's frame task and a weak posture task, with the
joints' position limits, each step clipped, until the pose is reached. The arm is redundant
(7 joints for a 6-D pose), so *which* configuration reaches the pose depends on that path;
the estimator's follower must start where the arm starts, or it follows another elbow
self-motion and scores joint rates the arm never needs (``docs/arm_feasibility.md``). Rather
than calling mink once per demonstration, :func:`place` does mink's arithmetic in numpy
for a batch (the same configurations, to rounding, where no limit binds), with the QP's
joint-limit constraints where they cut a step.

One iteration, for the tool at ``T_b = (R, p)`` and the target ``T_t = (R_t, p_t)`` (mink's
``FrameTask``: body-frame error and Jacobian; SE(3) tangents are ``[v; omega]``):

    e = log(T_b^-1 T_t)                              (the body twist to the target)
    J = -Jl^-1(e) [R^T J_p; R^T J_r]                 (jlog of T_t^-1 T_b = Jl^-1(e))
    dq = -(J^T J + (lambda + c_p^2) I)^-1 (J^T e + c_p^2 (q - q_home))
    q <- q + clip(dq, -STEP_CLIP, STEP_CLIP)

with ``J_p, J_r`` the site's world-frame Jacobian (``mj_jacSite``), ``lambda`` the
Levenberg-Marquardt damping and ``c_p`` the posture cost, until the position error is below
1e-5 m and the rotation error below 1e-4 rad. ``log`` and ``Jl^-1`` are SE(3)'s (Sola et al.,
"A micro Lie theory", eqs. 173-180, as mink implements them).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fabco_envs.arm import LIMIT_GAIN, POSTURE_COST
from fabco_feasibility.arm_chain import ChainPose, rotation_vectors

PLACEMENT_DAMPING = 1e-3
"""Levenberg-Marquardt damping of :meth:`fabco_envs.arm.ArmController.solve_pose`'s QP."""
STEP_CLIP = 0.05
"""Largest joint change (rad) of one placement iteration (``solve_pose``'s clip)."""
PLACEMENT_ITERATIONS = 200
"""Iterations of a reset's placement (``solve_pose``'s, from the home posture)."""
PLACED = (1e-5, 1e-4)
"""Position (m) and rotation (rad) errors at which the placement stops."""
MINK_BELOW = 4
"""Below this many poses :func:`place` calls mink for each (for so few rows mink's per-pose
cost is below that of the numpy iterations)."""
BOX_QP_ROUNDS = 30
"""Active-set rounds of :func:`box_qp` before a row is handed to mink."""
MINK_EPSILON = 1e-10
"""mink's float64 epsilon (``mink.lie.utils.get_epsilon``) on squared angles (rad^2)."""
_SMALL = 1e-4
"""Angles (rad) below which the Jacobians' coefficients come from their series."""


def skew(vectors: np.ndarray) -> np.ndarray:
    """Skew matrices ``[w]_x`` (B, 3, 3) of vectors (B, 3)."""
    out = np.zeros((*vectors.shape[:-1], 3, 3))
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -z, y, -x
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = z, -y, x
    return out


def so3_left_jacobian_inverse(omega: np.ndarray) -> np.ndarray:
    """``Jl^-1(w) = I - [w]/2 + beta [w]^2`` (B, 3, 3) with
    ``beta = (1 - theta sin(theta) / (2 (1 - cos(theta)))) / theta^2`` for rotation vectors
    (B, 3) (rad)."""
    theta2 = np.einsum("bi,bi->b", omega, omega)
    theta = np.sqrt(theta2)
    small = theta < _SMALL
    safe = np.where(small, 1.0, theta)
    beta = np.where(
        small,
        (1.0 + theta2 / 60.0) / 12.0,
        (1.0 - safe * np.sin(safe) / (2.0 * (1.0 - np.cos(safe)))) / np.where(small, 1.0, theta2),
    )
    w = skew(omega)
    return np.eye(3) - 0.5 * w + beta[:, None, None] * (w @ w)


def se3_log(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """``log T`` (B, 6) ``[v; omega]`` of transforms with rotations (B, 3, 3) and
    translations (B, 3): ``omega = log R``, ``v = V(omega)^-1 t``, where SE(3)'s ``V`` is
    SO(3)'s left Jacobian (mink's ``V^-1`` coefficient ``(1 - theta/2 cot(theta/2)) /
    theta^2`` is :func:`so3_left_jacobian_inverse`'s ``beta``)."""
    omega = rotation_vectors(rotation)
    v = np.einsum("bij,bj->bi", so3_left_jacobian_inverse(omega), translation)
    return np.concatenate([v, omega], axis=1)


def se3_left_jacobian_inverse(tangent: np.ndarray) -> np.ndarray:
    """SE(3)'s ``Jl^-1`` (B, 6, 6) at tangents (B, 6) ``[v; omega]``:
    ``[[Jl^-1(w), -Jl^-1(w) Q Jl^-1(w)], [0, Jl^-1(w)]]`` with Barfoot's ``Q(v, w)``; the
    identity where ``|w|^2 <`` :data:`MINK_EPSILON`, as mink has it."""
    v, omega = tangent[:, :3], tangent[:, 3:]
    theta2 = np.einsum("bi,bi->b", omega, omega)
    theta = np.sqrt(theta2)
    small = theta < _SMALL
    t = np.where(small, 1.0, theta)
    t2, t4 = t * t, t**4
    b = np.where(small, 1.0 / 6.0 + theta2 / 120.0, (t - np.sin(t)) / (t2 * t))
    c = np.where(small, -1.0 / 24.0 + theta2 / 720.0, (1.0 - 0.5 * t2 - np.cos(t)) / t4)
    d = np.where(small, -1.0 / 60.0, (2.0 * t - 3.0 * np.sin(t) + t * np.cos(t)) / (2.0 * t4 * t))
    big_v, w = skew(v), skew(omega)
    vw = big_v @ w
    wv = np.swapaxes(vw, 1, 2)
    wvw, vww = wv @ w, vw @ w
    q = (
        0.5 * big_v
        + b[:, None, None] * (wv + vw + wvw)
        - c[:, None, None] * (vww - np.swapaxes(vww, 1, 2) - 3.0 * wvw)
        + d[:, None, None] * (wvw @ w + w @ wvw)
    )
    inverse = so3_left_jacobian_inverse(omega)
    out = np.zeros((len(tangent), 6, 6))
    out[:, :3, :3] = out[:, 3:, 3:] = inverse
    out[:, :3, 3:] = -inverse @ q @ inverse
    # mink returns the identity below theta^2 = 1e-10 (whatever v): so does this, to match.
    out[theta2 < MINK_EPSILON] = np.eye(6)
    return out


def box_qp(
    hessian: np.ndarray, gradient: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``argmin 1/2 x^T H x + g^T x`` subject to ``lower <= x <= upper`` for B problems at
    once (H (B, n, n) positive definite, the rest (B, n)), by active sets: the variables at a
    bound are fixed there, the others solved for; the free variable furthest past a bound
    joins, else the fixed one whose multiplier has the most wrong sign leaves, until neither
    happens (then the optimality conditions hold). Returns x (B, n) and which rows converged
    (B,) bool (within :data:`BOX_QP_ROUNDS`)."""
    count, n = gradient.shape
    at_lower, at_upper = np.zeros((count, n), bool), np.zeros((count, n), bool)
    eye = np.eye(n, dtype=bool)
    rows = np.arange(count)
    for _ in range(BOX_QP_ROUNDS):
        fixed = at_lower | at_upper
        free = ~fixed
        bound = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
        reduced = np.where(free[:, :, None] & free[:, None, :], hessian, 0.0)
        reduced = np.where(eye & fixed[:, :, None], 1.0, reduced)
        rhs = np.where(free, -(gradient + np.einsum("bij,bj->bi", hessian, bound)), bound)
        x = np.linalg.solve(reduced, rhs[..., None])[..., 0]
        slope = np.einsum("bij,bj->bi", hessian, x) + gradient
        # One change per row and round: the worst bound passed joins, else the worst
        # wrong-signed multiplier leaves.
        past = np.where(free, np.maximum(lower - x, x - upper), 0.0)
        wrong = np.where(at_lower, -slope, np.where(at_upper, slope, 0.0))
        wrong = np.where(lower < upper, wrong, 0.0)
        joins, leaves = past.max(axis=1) > 0.0, wrong.max(axis=1) > 0.0
        converged = ~joins & ~leaves
        if converged.all():
            break
        j = past.argmax(axis=1)
        below = x[rows, j] < lower[rows, j]
        at_lower[rows[joins & below], j[joins & below]] = True
        at_upper[rows[joins & ~below], j[joins & ~below]] = True
        out = ~joins & leaves
        k = wrong.argmax(axis=1)
        at_lower[rows[out], k[out]] = at_upper[rows[out], k[out]] = False
    return x, converged


def placement_step(
    reached: ChainPose,
    position: np.ndarray,
    rotation: np.ndarray,
    q: np.ndarray,
    home: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The QP of mink's placement step, ``min 1/2 dq^T H dq + g^T dq``: ``H`` (B, 7, 7) and
    ``g`` (B, 7) (module docstring) at configurations ``q`` (B, 7) whose forward kinematics
    are ``reached``, towards the tool poses ``position`` (B, 3), ``rotation`` (B, 3, 3),
    pulled weakly to ``home`` (7,)."""
    r_t = np.swapaxes(reached.rotation, 1, 2)
    error = se3_log(r_t @ rotation, np.einsum("bij,bj->bi", r_t, position - reached.position))
    local = np.concatenate([r_t @ reached.jacobian[:, :3], r_t @ reached.jacobian[:, 3:]], axis=1)
    jacobian = -se3_left_jacobian_inverse(error) @ local
    posture = POSTURE_COST**2
    hessian = np.swapaxes(jacobian, 1, 2) @ jacobian + (PLACEMENT_DAMPING + posture) * np.eye(7)
    gradient = np.einsum("bji,bj->bi", jacobian, error) + posture * (q - home)
    return hessian, gradient


def place(
    forward: Callable[[np.ndarray], ChainPose],
    position: np.ndarray,
    rotation: np.ndarray,
    home: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    exact: Callable[[int], np.ndarray],
) -> np.ndarray:
    """Configurations (B, 7) placing the tool at ``position`` (B, 3), ``rotation`` (B, 3, 3)
    from ``home`` (7,) as ``ArmController.solve_pose`` does, within the joint range
    ``low`` .. ``high`` (7,) less its margin (rad).

    ``forward``: forward kinematics of configurations (n, 7); ``exact(row)``: the env's own
    solver for row ``row``, used for fewer than :data:`MINK_BELOW` rows. Where mink's
    joint-limit constraints (a step of at most ``LIMIT_GAIN`` of the room left) cut a step,
    the step is that constrained QP's (:func:`box_qp`); a row whose QP does not settle is
    placed by ``exact(row)`` instead.
    """
    count = len(position)
    if count < MINK_BELOW:
        return np.array([exact(row) for row in range(count)]).reshape(count, len(home))
    q = np.tile(np.asarray(home, dtype=float), (count, 1))
    out = np.empty_like(q)
    rows = np.arange(count)
    reached = forward(q)
    for _ in range(PLACEMENT_ITERATIONS):
        if not rows.size:
            break
        hessian, gradient = placement_step(reached, position[rows], rotation[rows], q, home)
        step = -np.linalg.solve(hessian, gradient[..., None])[..., 0]
        lower, upper = -LIMIT_GAIN * (q - low), LIMIT_GAIN * (high - q)
        limited = np.flatnonzero(((step > upper) | (step < lower)).any(axis=1))
        if limited.size:
            # mink's joint-limit rows of the QP are active: solve it with them.
            step[limited], solved = box_qp(
                hessian[limited], gradient[limited], lower[limited], upper[limited]
            )
            failed = limited[~solved]
            for row in rows[failed]:
                out[row] = exact(int(row))
            if failed.size:
                keep = np.ones(len(rows), bool)
                keep[failed] = False
                rows, q, step = rows[keep], q[keep], step[keep]
                if not rows.size:
                    break
        q = q + np.clip(step, -STEP_CLIP, STEP_CLIP)
        reached = forward(q)
        linear = np.linalg.norm(position[rows] - reached.position, axis=1)
        angular = np.linalg.norm(
            rotation_vectors(np.swapaxes(reached.rotation, 1, 2) @ rotation[rows]), axis=1
        )
        done = (linear < PLACED[0]) & (angular < PLACED[1])
        out[rows[done]] = q[done]
        rows, q = rows[~done], q[~done]
        reached = ChainPose(
            reached.position[~done], reached.rotation[~done], reached.jacobian[~done]
        )
    out[rows] = q
    return out
