"""The arm's kinematic chain in numpy: forward kinematics and the tool's Jacobian for a batch
of joint configurations at once, read from a compiled MuJoCo model's own kinematic tree.

:class:`KinematicChain` walks the bodies from the world to the tool site's body as
``mj_kinematics`` does, with the compiled model's ``body_pos``, ``body_quat``, ``jnt_axis``,
``jnt_pos``, ``qpos0``, ``site_pos`` and ``site_quat`` (so it is the same arm as the env's, no
hand-typed table). For body i with parent p (world: ``x = 0``, ``R = I``) and hinge joint j
(axis ``a``, anchor ``c`` in the body frame, angle ``theta = q_j - qpos0_j``):

    x_i = x_p + R_p b_i,                  R'_i = R_p F_i          (F_i = mat(body_quat_i))
    anchor_j = x_i + R'_i c,              axis_j = R'_i a
    R_i = R'_i Rot(a, theta),             x_i = anchor_j - R_i c

with ``Rot(a, theta) = a a^T + cos(theta) (I - a a^T) + sin(theta) [a]_x`` (Rodrigues). The
tool site is at ``x_s = x_b + R_b site_pos`` with ``R_s = R_b mat(site_quat)``, and the
site's world-frame Jacobian (6, 7) has the columns (``mj_jacSite``'s, for hinges)

    J_j = [axis_j x (x_s - anchor_j);  axis_j].

Rotation maths shared by the estimator live here too: Euler angles <-> matrices, and
:func:`rotation_vectors` (``log R``, via the quaternion as ``mju_mat2Quat`` +
``mju_quat2Vel`` do, exact at 0 and at pi).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

# ----------------------------------------------------------------------------- rotations
MUJOCO_ROTATIONS = 8
"""Below this many rotations, :func:`euler_matrices` and :func:`rotation_vectors` loop over
MuJoCo's C functions (a few microseconds each; numpy's per-call cost dominates there: the
online estimator's one pose at a time)."""


def euler_matrices(euler: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) of extrinsic xyz Euler angles (T, 3) (rad):
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``, the pose convention of :mod:`fabco_envs.arm`
    (MuJoCo's ``mju_euler2Quat`` "XYZ" + ``mju_quat2Mat`` below :data:`MUJOCO_ROTATIONS`)."""
    if len(euler) < MUJOCO_ROTATIONS:
        out, quat = np.empty((len(euler), 3, 3)), np.empty(4)
        for i, angles in enumerate(np.asarray(euler, dtype=np.float64)):
            mujoco.mju_euler2Quat(quat, angles, "XYZ")
            mujoco.mju_quat2Mat(out[i].reshape(9), quat)
        return out
    c, s = np.cos(euler), np.sin(euler)
    cr, cp, cy = c[:, 0], c[:, 1], c[:, 2]
    sr, sp, sy = s[:, 0], s[:, 1], s[:, 2]
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], axis=-1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], axis=-1),
            np.stack([-sp, cp * sr, cp * cr], axis=-1),
        ],
        axis=-2,
    )


def matrix_eulers(matrices: np.ndarray) -> np.ndarray:
    """Extrinsic xyz Euler angles (T, 3) (rad) of rotation matrices (T, 3, 3), as
    :func:`fabco_envs.arm.tool_pose` reads them: ``roll = atan2(R21, R22)``,
    ``pitch = -asin(R20)``, ``yaw = atan2(R10, R00)``."""
    return np.stack(
        [
            np.arctan2(matrices[:, 2, 1], matrices[:, 2, 2]),
            -np.arcsin(np.clip(matrices[:, 2, 0], -1.0, 1.0)),
            np.arctan2(matrices[:, 1, 0], matrices[:, 0, 0]),
        ],
        axis=-1,
    )


def matrix_quaternions(matrices: np.ndarray) -> np.ndarray:
    """Unit quaternions (T, 4), ``[w, x, y, z]``, of rotation matrices (T, 3, 3): the
    numerically best of the four (Shepperd) branches per matrix, as ``mju_mat2Quat``."""
    m = matrices
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    trace = m00 + m11 + m22
    branch = np.argmax(np.stack([trace, m00, m11, m22], axis=-1), axis=-1)
    d21, d02, d10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    s01, s02, s12 = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    big = np.sqrt(
        np.maximum(
            1.0 + np.choose(branch, [trace, 2 * m00 - trace, 2 * m11 - trace, 2 * m22 - trace]),
            1e-300,
        )
    )
    # Branch k: 2 q_k = big, the others (difference or sum of off-diagonals) / big.
    quat = np.stack(
        [
            np.choose(branch, [big * big, d21, d02, d10]),
            np.choose(branch, [d21, big * big, s01, s02]),
            np.choose(branch, [d02, s01, big * big, s12]),
            np.choose(branch, [d10, s02, s12, big * big]),
        ],
        axis=-1,
    ) / (2.0 * big[:, None])
    return quat / np.linalg.norm(quat, axis=-1, keepdims=True)


def rotation_vectors(matrices: np.ndarray) -> np.ndarray:
    """Rotation vectors (T, 3) (rad, angle in [0, pi]) of rotation matrices (T, 3, 3)
    (``log R``).

    With ``d = [R21 - R12, R02 - R20, R10 - R01] = 2 sin(theta) n`` and
    ``1 + tr R = 2 (1 + cos(theta))``: ``theta = 2 atan2(|d|, 1 + tr R)`` and the vector
    ``theta d / |d|`` (the half-angle form, exact at 0). Near pi, where ``d`` vanishes, the
    quaternion of :func:`matrix_quaternions` gives the axis (``2 atan2(|v|, w) v / |v|``, w >= 0).
    Below :data:`MUJOCO_ROTATIONS` matrices, MuJoCo's ``mju_mat2Quat`` + ``mju_quat2Vel``
    (the same numbers to ~1e-15).
    """
    m = matrices
    if len(m) < MUJOCO_ROTATIONS:
        out, quat = np.empty((len(m), 3)), np.empty(4)
        for i, matrix in enumerate(np.asarray(m, dtype=np.float64)):
            mujoco.mju_mat2Quat(quat, matrix.reshape(9))
            mujoco.mju_quat2Vel(out[i], quat, 1.0)
        return out
    d = (m - np.swapaxes(m, 1, 2))[:, _SKEW_ROWS, _SKEW_COLUMNS]
    cos_part = 1.0 + np.einsum("tii->t", m)
    size = np.sqrt(np.einsum("ti,ti->t", d, d))
    # d = 0 gives angle 0 (or pi, handled below): the vector is 0 whatever the factor.
    vectors = d * (2.0 * np.arctan2(size, cos_part) / np.maximum(size, 1e-300))[:, None]
    if len(m) and cos_part.min() < NEAR_HALF_TURN:
        turned = np.flatnonzero(cos_part < NEAR_HALF_TURN)
        quat = matrix_quaternions(m[turned])
        quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
        sin_half = np.linalg.norm(quat[:, 1:], axis=-1)
        half = np.arctan2(sin_half, quat[:, 0])
        vectors[turned] = quat[:, 1:] * (2.0 * half / np.maximum(sin_half, 1e-300))[:, None]
    return vectors


_SKEW_ROWS, _SKEW_COLUMNS = np.array([2, 0, 1]), np.array([1, 2, 0])
NEAR_HALF_TURN = 0.5
"""``1 + tr R`` below which (rotations over ~139 degrees) :func:`rotation_vectors` reads the
axis from the quaternion rather than from the skew part."""


_IDENTITY = np.eye(3)[None]


def _columns(offset: np.ndarray, parts: list[np.ndarray]) -> np.ndarray:
    return np.column_stack([offset, *parts])


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    matrix = np.empty(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(quat, dtype=float))
    return matrix.reshape(3, 3)


# ----------------------------------------------------------------------------- the chain
@dataclass(frozen=True)
class ChainPose:
    """Forward kinematics of B configurations: the tool site's ``position`` (B, 3) (m),
    ``rotation`` (B, 3, 3) and world-frame ``jacobian`` (B, 6, 7) (rows x, y, z, then the
    angular velocity)."""

    position: np.ndarray
    rotation: np.ndarray
    jacobian: np.ndarray


@dataclass(frozen=True)
class _Link:
    """One body of the chain: its joint's column of ``q`` (-1: none), its anchor ``c`` in
    its frame, and the columns ``[b, F a, F c, F a a^T, F (I - a a^T), F [a]x]`` (3, 12)
    that one product with the parent's rotation turns into everything the body needs."""

    joint: int
    anchor: np.ndarray
    columns: np.ndarray
    offset_anchor: bool


class KinematicChain:
    """Forward kinematics and the site Jacobian of a serial chain of hinge joints, batched.

    Args:
        model: a compiled MuJoCo model.
        site: the tool site's id.
        joints: the chain's joint names, in the order of the columns of ``q``.

    Raises ``ValueError`` if a body between the world and the site has a joint that is not
    a hinge among ``joints``, or one of ``joints`` is not on that path.
    """

    def __init__(self, model: mujoco.MjModel, site: int, joints: Sequence[str]) -> None:
        columns = {model.joint(name).id: i for i, name in enumerate(joints)}
        self.qpos0 = np.zeros(len(joints))
        bodies, body = [], int(model.site_bodyid[site])
        while body != 0:
            bodies.append(body)
            body = int(model.body_parentid[body])
        links, seen = [], set()
        for body in reversed(bodies):
            body_joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == body]
            if len(body_joints) > 1 or any(j not in columns for j in body_joints):
                raise ValueError(
                    f"body {model.body(body).name}: the chain needs at most one hinge of {joints}"
                )
            frame = _quat_matrix(model.body_quat[body])
            if not body_joints:
                parts = [np.zeros(3), np.zeros(3), frame, np.zeros((3, 3)), np.zeros((3, 3))]
                links.append(_Link(-1, np.zeros(3), _columns(model.body_pos[body], parts), False))
                continue
            j = body_joints[0]
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"joint {model.joint(j).name}: the chain supports hinges only")
            seen.add(j)
            a = model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j])
            skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            outer = np.outer(a, a)
            parts = [
                frame @ a,
                frame @ model.jnt_pos[j],
                frame @ outer,
                frame @ (np.eye(3) - outer),
                frame @ skew,
            ]
            links.append(
                _Link(
                    columns[j],
                    model.jnt_pos[j].copy(),
                    _columns(model.body_pos[body], parts),
                    bool(np.any(model.jnt_pos[j])),
                )
            )
            self.qpos0[columns[j]] = model.qpos0[model.jnt_qposadr[j]]
        if missing := [name for name in joints if model.joint(name).id not in seen]:
            raise ValueError(f"joints {missing} are not between the world and the tool site")
        self.links = links
        self.n_joints = len(joints)
        self.site_offset = model.site_pos[site].copy()
        self.site_frame = _quat_matrix(model.site_quat[site])

    def forward(self, q: np.ndarray) -> ChainPose:
        """Tool site pose and Jacobian of configurations ``q`` (B, 7) (rad)."""
        q = np.asarray(q, dtype=float)
        batch = len(q)
        theta = q - self.qpos0
        cos, sin = np.cos(theta)[:, :, None, None], np.sin(theta)[:, :, None, None]
        position = np.zeros((batch, 3))
        rotation = _IDENTITY  # the world's; rows broadcast until the first joint
        axes = np.empty((batch, self.n_joints, 3))
        anchors = np.empty((batch, self.n_joints, 3))
        for link in self.links:
            # One (3B, 3) x (3, 12) product: R_p [b, F a, F c, F aa^T, F (I - aa^T), F [a]x].
            out = (rotation.reshape(-1, 3) @ link.columns).reshape(-1, 3, 12)
            position = position + out[:, :, 0]
            if link.joint < 0:
                rotation = out[:, :, 3:6]
                continue
            k = link.joint
            axes[:, k] = out[:, :, 1]
            anchors[:, k] = position + out[:, :, 2]
            rotation = out[:, :, 3:6] + cos[:, k] * out[:, :, 6:9] + sin[:, k] * out[:, :, 9:12]
            if link.offset_anchor:
                position = anchors[:, k] - rotation @ link.anchor
        site = position + rotation @ self.site_offset
        lever = site[:, None, :] - anchors
        linear = np.stack(
            [
                axes[..., 1] * lever[..., 2] - axes[..., 2] * lever[..., 1],
                axes[..., 2] * lever[..., 0] - axes[..., 0] * lever[..., 2],
                axes[..., 0] * lever[..., 1] - axes[..., 1] * lever[..., 0],
            ],
            axis=1,
        )
        jacobian = np.concatenate([linear, np.swapaxes(axes, 1, 2)], axis=1)
        return ChainPose(site, rotation @ self.site_frame, jacobian)
