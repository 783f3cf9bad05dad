"""Feasibility that knows the arm: its kinematics, its joint limits and its reach.

The box and norm priors of :mod:`fabco_policies.robot_prior` are true for the floating v0
robot and false for an arm, whose reach is not a box and whose attainable tool speed depends
on its configuration. For the v1 envs the demonstrated pose sequence is followed with the
arm's own model (:class:`ArmKinematics`: the Franka of :mod:`fabco_envs.arm`, placed as the
env places it), by warm-started inverse kinematics under the controller's joint-range
constraint, and every step is scored from what the arm would need (pure functions below).

For step t (the transition ``p_t -> p_{t+1}``; the demonstrator at rest before the first and
after the last pose), with ``q_t`` the joint configuration the IK follows to ``p_t``,
``J_t`` the tool's (6, 7) world-frame Jacobian there and ``xi_t`` the demonstrated tool
twist (``(p_{t+1} - p_t) / dt`` for the position, ``log(R_{t+1} R_t^T) / dt`` for the
rotation, world frame):

- **joint velocity** (:func:`joint_rates`, :func:`velocity_scale`):
  ``qdot_t = J_t^T (J_t J_t^T + mu^2 I)^-1 xi_t``, the least-norm joint velocity the
  controller's QP picks; the largest share of the step the joints allow is

      s^v_t = min(1, min_i  vmax_{t,i} (1 + slack) / |qdot_{t,i}|)

  where ``vmax_{t,i}`` is the joint's speed limit, lowered (for motion towards a range end)
  to the controller's ``LIMIT_GAIN * room / dt`` (:data:`fabco_envs.arm.LIMIT_GAIN`). Near a
  singularity ``qdot`` grows without bound and ``s^v`` falls to 0: this is the twist the arm
  can reach at that configuration.
- **joint acceleration** (:func:`acceleration_scale`): with ``qdot_{-1} = 0``,

      s^a_t = min(1, min_i  amax_i dt (1 + slack) / |qdot_{t,i} - qdot_{t-1,i}|)

  with Franka's published joint acceleration limits ``amax`` (:data:`FRANKA_MAX_JOINT_ACCEL`).
- **reach** (:func:`reach_excess_pose`): ``rho_{t,d} = max(0, |p_{t+1,d} - FK(q_{t+1})_d| -
  tol_d)``: how far the next pose lies from the closest pose the IK reaches (joint ranges
  enforced, so a motion that needs a joint past its limit, or an orientation the arm cannot
  take there, shows up here), past 1 mm / 10 mrad.

The parts of the step the arm cannot make, per pose component d (m or rad per step):

    u_{t,d} = (1 - s^v_t) |Delta p_{t,d}| + (1 - s^a_t) |Delta p_{t,d} - Delta p_{t-1,d}|

with ``Delta p_t = p_{t+1} - p_t`` (angles wrapped), and the estimator
(``estimator="kinematic"`` of :class:`fabco_policies.dynamics.DynamicsModels`) is

    f_{t,d} = exp(-e_{t,d}/sigma_{f,d} - v_{t,d}/sigma_limit - u_{t,d}/sigma_limit
                  - rho_{t,d}/sigma_reach)
    f_t = min_d f_{t,d}

with ``e`` the IDM -> FDM error and ``v`` the Cartesian rate-limit excess of the ``"fabco"``
estimator (the controller's rate limiter is part of the arm), sigma_limit = 2 mm / 10 mrad
and sigma_reach = 2 mm / 10 mrad per step. The IDM still labels the actions.

What the model does not know: the controller's collision avoidance (links against the table
and the obstacles) is not part of the IK here, and the IK follows one configuration (the
warm-started one, as the controller does); another branch of the redundant arm may reach a
pose this one does not.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

import mujoco
import numpy as np

from fabco_envs import arm as arm_module
from fabco_envs.arm import (
    ARM_JOINTS,
    HOME_CONFIGURATION,
    LIMIT_GAIN,
    TOOL_SITE,
    ArmController,
    ArmLimits,
    attach_arm,
    franka_assets_dir,
)
from fabco_envs.tasks import task_spec
from fabco_policies.feasibility import POSE_DIM, pose_difference

FRANKA_MAX_JOINT_ACCEL = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""Franka's published joint acceleration limits (rad/s^2), joints 1-7."""
ARM_SLACK = 0.2
"""Relative margin on the arm's speed and acceleration limits (Cartesian and joint): the v1
arm's joint servos overshoot the Cartesian speed limit by up to 18 % in its own robot data
(``docs/arm.md``, "What falls short"), so motion within 20 % of a limit is the arm's own."""
REACH_TOLERANCE = (0.001, 0.01)
"""Pose residuals (m, rad) the IK may leave and still count as reached (the env's reset
accepts 1 mm; ``benchmarks/arm_reach.py`` 1 mm / 0.01 rad)."""
DEFAULT_SIGMA_REACH_ARM = (0.002, 0.01)
"""Scales (m, rad) on which the distance to the closest reached pose lowers f_{t,d}."""
RATE_DAMPING = 1e-4
"""Damping ``mu`` of the least-norm joint rates (m, rad): tiny, so the rates near a
singularity grow as the controller's (damping 1e-6) do."""
IK_DAMPING = 1e-3
"""Damping of the iterative IK's steps (keeps them bounded at a singularity)."""
IK_CONVERGED = (1e-5, 1e-4)
"""IK residuals (m, rad) at which the iterations stop: a hundredth of :data:`REACH_TOLERANCE`."""
IK_MAX_STEP = 0.2
"""Largest joint change (rad) of one IK iteration."""
FOLLOW_ITERATIONS = 4
"""IK iterations per pose along a sequence (warm-started from the previous pose's solution;
Newton steps converge in one or two for steps the arm can make)."""
START_ITERATIONS = 200
"""IK iterations for the first pose (from the home posture, as the env's reset)."""
_EYE6 = np.eye(6)
_IK_REGULARISER = IK_DAMPING**2 * np.eye(6)
FAR_OUTSIDE_REACH = 0.5
"""Poses this far (m) beyond the arm's longest reach are refused as input errors (another
frame or unit), not scored."""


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
def euler_matrices(euler: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) of extrinsic xyz Euler angles (T, 3) (rad):
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``, the pose convention of :mod:`fabco_envs.arm`."""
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


def rotation_vectors(matrices: np.ndarray) -> np.ndarray:
    """Rotation vectors (T, 3) (rad) of rotation matrices (T, 3, 3) with angles below pi
    (``log R``; exact at 0, within 1e-6 rad of pi)."""
    trace = np.einsum("tii->t", matrices)
    angle = np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))
    skew = np.stack(
        [
            matrices[:, 2, 1] - matrices[:, 1, 2],
            matrices[:, 0, 2] - matrices[:, 2, 0],
            matrices[:, 1, 0] - matrices[:, 0, 1],
        ],
        axis=-1,
    )
    sin = np.sin(angle)
    factor = np.where(sin > 1e-9, angle / np.maximum(2.0 * sin, 1e-18), 0.5)
    return skew * factor[:, None]


def pose_twists(poses: np.ndarray, dt: float) -> np.ndarray:
    """World-frame tool twists (T, 6) of the steps ``p_t -> p_{t+1}`` of ``poses`` (T, 6),
    the last pose held (``xi_{T-1} = 0``): ``(p_{t+1} - p_t) / dt`` and
    ``log(R_{t+1} R_t^T) / dt`` (rotation vector, rad/s); m/s and rad/s."""
    poses = np.asarray(poses, dtype=float)
    nxt = np.vstack([poses[1:], poses[-1:]])
    rot, rot_next = euler_matrices(poses[:, 3:]), euler_matrices(nxt[:, 3:])
    angular = rotation_vectors(rot_next @ np.swapaxes(rot, 1, 2))
    return np.hstack([nxt[:, :3] - poses[:, :3], angular]) / dt


def joint_rates(
    jacobian: np.ndarray, twists: np.ndarray, damping: float = RATE_DAMPING
) -> np.ndarray:
    """Least-norm joint velocities (T, 7) for tool twists (T, 6) at Jacobians (T, 6, 7):
    ``qdot = J^T (J J^T + mu^2 I)^-1 xi``."""
    jjt = jacobian @ np.swapaxes(jacobian, 1, 2) + damping**2 * _EYE6
    return np.einsum("tji,tj->ti", jacobian, np.linalg.solve(jjt, twists[..., None])[..., 0])


def joint_speed_caps(
    q: np.ndarray,
    rates: np.ndarray,
    joint_range: np.ndarray,
    max_velocity: np.ndarray,
    margin: float,
    dt: float,
) -> np.ndarray:
    """Per-joint speed caps (T, 7) (rad/s) at ``q`` (T, 7) for motion ``rates`` (T, 7): the
    joint's speed limit, or towards a range end ``LIMIT_GAIN * room / dt`` if lower (the
    controller's position limit, with ``room`` the distance to the range less ``margin``)."""
    low, high = joint_range[:, 0] + margin, joint_range[:, 1] - margin
    room = np.maximum(np.where(rates > 0, high - q, q - low), 0.0)
    return np.minimum(max_velocity, LIMIT_GAIN * room / dt)


def velocity_scale(rates: np.ndarray, caps: np.ndarray, slack: float = ARM_SLACK) -> np.ndarray:
    """``s^v_t = min(1, min_i caps_i (1 + slack) / |rates_i|)`` (T,) for (T, 7) arrays: the
    largest share of each step the joints can make in one period."""
    ratio = caps * (1.0 + slack) / np.maximum(np.abs(rates), 1e-12)
    return np.minimum(1.0, ratio.min(axis=1))


def acceleration_scale(
    rates: np.ndarray, max_accel: np.ndarray, dt: float, slack: float = ARM_SLACK
) -> np.ndarray:
    """``s^a_t = min(1, min_i amax_i dt (1 + slack) / |qdot_t,i - qdot_{t-1},i|)`` (T,),
    the joints at rest before the first step (``qdot_{-1} = 0``)."""
    change = np.diff(np.vstack([np.zeros((1, rates.shape[1])), rates]), axis=0)
    ratio = np.asarray(max_accel) * dt * (1.0 + slack) / np.maximum(np.abs(change), 1e-12)
    return np.minimum(1.0, ratio.min(axis=1))


def unmade_step(steps: np.ndarray, s_velocity: np.ndarray, s_accel: np.ndarray) -> np.ndarray:
    """``u_{t,d} = (1 - s^v_t)|Delta p_{t,d}| + (1 - s^a_t)|Delta p_{t,d} - Delta p_{t-1,d}|``
    (T, 6), m and rad per step, for pose steps ``Delta p`` (T, 6) (wrapped; at rest before)."""
    change = np.diff(np.vstack([np.zeros((1, POSE_DIM)), steps]), axis=0)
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
) -> np.ndarray:
    """The arm's terms of ``-ln f_{t,d}`` (T, 6): ``u_{t,d}/sigma_limit + rho_{t,d}/sigma_reach``
    for the T steps of ``poses`` (T, 6) followed by ``trace`` (module docstring); rad, m."""
    poses = np.asarray(poses, dtype=float)
    nxt = np.vstack([poses[1:], poses[-1:]])
    steps = pose_difference(nxt, poses)
    rates = joint_rates(trace.jacobian, pose_twists(poses, dt))
    caps = joint_speed_caps(trace.q, rates, joint_range, max_velocity, margin, dt)
    unmade = unmade_step(
        steps,
        velocity_scale(rates, caps, slack),
        acceleration_scale(rates, max_accel, dt, slack),
    )
    residual_next = np.vstack([trace.residual[1:], trace.residual[-1:]])
    return unmade / np.repeat(sigma_limit, 3) + reach_excess_pose(residual_next) / np.repeat(
        sigma_reach, 3
    )


# ----------------------------------------------------------------------------- the arm model
def is_arm_task(task: str) -> bool:
    """Whether ``task``'s env is a v1 arm env (:class:`fabco_envs.arm_task_env.ArmTaskMixin`)."""
    from fabco_envs.arm_task_env import ArmTaskMixin

    return issubclass(task_spec(task).env_class, ArmTaskMixin)


def robot_description(task: str, arm_limits: ArmLimits | None = None) -> dict:
    """What a model trained on ``task``'s robot data knows its robot by (JSON).

    For an arm task: the MJCF files (Gymnasium-Robotics' Franka), a sha256 over their bytes
    and the constants that attach the tool to them, the base placement and the arm's limits;
    for a v0 task: the scene file the floating tool lives in and its sha256.
    """
    env_class = task_spec(task).env_class
    if not is_arm_task(task):
        from fabco_envs.task_env import ASSETS

        scene = ASSETS / env_class.scene_file
        return {
            "name": "floating tool (v0)",
            "env": task,
            "mjcf": [scene.name],
            "mjcf_sha256": hashlib.sha256(scene.read_bytes()).hexdigest(),
        }
    folder = franka_assets_dir()
    files = ["assets.xml", "chain.xml"]
    digest = hashlib.sha256()
    for name in files:
        digest.update((folder / name).read_bytes())
    attach = {
        "block_centre_from_flange": arm_module.BLOCK_CENTRE_FROM_FLANGE,
        "peg_tip_from_block": arm_module.PEG_TIP_FROM_BLOCK,
        "finger_closed": arm_module.FINGER_CLOSED,
        "base_pos": list(env_class.arm_base_pos),
        "base_yaw": env_class.arm_base_yaw,
    }
    digest.update(json.dumps(attach, sort_keys=True).encode())
    return {
        "name": "Franka Emika Panda (gymnasium-robotics kitchen_franka)",
        "env": task,
        "mjcf": [f"gymnasium_robotics/envs/assets/kitchen_franka/franka_assets/{f}" for f in files],
        "mjcf_sha256": digest.hexdigest(),
        "attach": attach,
        "arm_limits": json.loads(json.dumps((arm_limits or ArmLimits()).to_dict())),
    }


def robot_mismatch(saved: dict, current: dict) -> str | None:
    """One line naming how a saved :func:`robot_description` differs from ``current``, or None."""
    for key in ("name", "env", "mjcf_sha256", "attach", "arm_limits"):
        if saved.get(key) != current.get(key):
            if key == "mjcf_sha256":
                return (
                    f"robot model hash {str(saved.get(key))[:12]} (installed "
                    f"{str(current.get(key))[:12]}: another MJCF or tool attachment)"
                )
            return f"robot {key} {saved.get(key)!r} (installed {current.get(key)!r})"
    return None


def _rotation_vector(matrix: np.ndarray) -> np.ndarray:
    quat, vector = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(matrix).ravel())
    mujoco.mju_quat2Vel(vector, quat, 1.0)
    return vector


class ArmKinematics:
    """The v1 arm's kinematic model for a task: forward kinematics, Jacobian and IK.

    Built like the env builds its arm (:func:`fabco_envs.arm.attach_arm` at the env class's
    ``arm_base_pos`` / ``arm_base_yaw``) in an empty scene: kinematics only, no contacts.

    Args:
        task: a v1 task id or short name.
        arm_limits: the arm's limits (joint ranges, speed limits, margin); default Franka's.
    """

    def __init__(self, task: str, arm_limits: ArmLimits | None = None) -> None:
        if not is_arm_task(task):
            raise ValueError(f"{task} has no arm: the kinematic estimator is for the v1 envs")
        env_class = task_spec(task).env_class
        self.limits = arm_limits or ArmLimits()
        spec = mujoco.MjSpec()
        attach_arm(spec, env_class.arm_base_pos, env_class.arm_base_yaw)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site(TOOL_SITE).id
        self.qpos_adr = np.array([self.model.joint(n).qposadr[0] for n in ARM_JOINTS])
        self.dof_adr = np.array([self.model.joint(n).dofadr[0] for n in ARM_JOINTS])
        self.joint_range = np.array(
            self.limits.joint_range
            if self.limits.joint_range is not None
            else [self.model.jnt_range[self.model.joint(n).id] for n in ARM_JOINTS]
        )
        self.max_velocity = np.array(self.limits.max_joint_velocity)
        self.max_accel = np.array(FRANKA_MAX_JOINT_ACCEL)
        margin = self.limits.joint_margin
        self._low, self._high = self.joint_range[:, 0] + margin, self.joint_range[:, 1] - margin
        self._jac = np.zeros((6, self.model.nv))
        low, high = env_class.workspace_low, env_class.workspace_high
        centre = np.concatenate([(np.asarray(low) + np.asarray(high)) / 2, np.zeros(3)])
        # The env's home posture, solved as the env solves it (mink, from Franka's posture).
        controller = ArmController(
            self.model, dataclasses.replace(self.limits, collision_avoidance=False), (), 0.05
        )
        self.home, _ = controller.solve_pose(self.data, centre, np.array(HOME_CONFIGURATION))
        self.shoulder, self.longest_reach = self._reach_sphere()

    def _reach_sphere(self) -> tuple[np.ndarray, float]:
        """Joint 2's anchor (the shoulder) and an upper bound (m) on the tool's distance from
        it: the sum of the distances between successive joint anchors and to the tool."""
        self._forward(self.home)
        anchors = [self.data.xanchor[self.model.joint(n).id].copy() for n in ARM_JOINTS[1:]]
        points = [*anchors, self.data.site_xpos[self.site].copy()]
        length = sum(float(np.linalg.norm(b - a)) for a, b in zip(points, points[1:], strict=False))
        return anchors[0], length

    def _forward(self, q: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self.site)

    def _error(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        now = self.data.site_xmat[self.site].reshape(3, 3)
        return np.concatenate(
            [position - self.data.site_xpos[self.site], _rotation_vector(rotation @ now.T)]
        )

    def _iterate(
        self,
        position: np.ndarray,
        rotation: np.ndarray,
        q: np.ndarray,
        iterations: int,
        redistribute: bool = True,
    ) -> np.ndarray:
        """Damped Gauss-Newton steps towards the tool pose within the joint ranges.

        ``redistribute``: a joint at its range's end drops out of the next solve and the
        others take over (any configuration that reaches the pose: placing the arm, as the
        env's reset does). Otherwise each step is scaled down until no joint passes its range
        (as the arm's controller scales a command whose motion would pass a joint limit): the
        tool stops short along the step and the shortfall stays in the residual.
        """
        moved = True
        for _ in range(iterations):
            self._forward(q)
            error = self._error(position, rotation)
            if abs(error[:3]).max() < IK_CONVERGED[0] and abs(error[3:]).max() < IK_CONVERGED[1]:
                moved = False
                break
            jac = self._jac[:, self.dof_adr]
            free = np.ones(7)
            for _pass in range(3 if redistribute else 1):
                jf = jac * free
                step = jf.T @ np.linalg.solve(jf @ jf.T + _IK_REGULARISER, error)
                step = np.clip(step, -IK_MAX_STEP, IK_MAX_STEP)
                blocked = ((q + step < self._low) | (q + step > self._high)) & (free > 0)
                if not blocked.any():
                    break
                if not redistribute:
                    room = np.where(step > 0, self._high - q, q - self._low)
                    share = np.maximum(room, 0.0) / np.maximum(np.abs(step), 1e-12)
                    step = step * min(1.0, float(share.min()))
                    break
                free[blocked] = 0.0
            q = np.clip(q + step, self._low, self._high)
        if moved:
            self._forward(q)
        return q

    def solve(
        self, pose: np.ndarray, start: np.ndarray, iterations: int = START_ITERATIONS
    ) -> tuple[np.ndarray, np.ndarray]:
        """Joint configuration (7,) putting the tool at ``pose`` (6,) from ``start`` (7,),
        and the residual ``pose - FK(q)`` (6,) (m, rad)."""
        rotation = euler_matrices(np.asarray(pose[3:], dtype=float)[None])[0]
        q = self._iterate(np.asarray(pose[:3], dtype=float), rotation, start, iterations)
        return q, pose_difference(pose, self.tool_pose())

    def tool_pose(self) -> np.ndarray:
        """The tool pose (6,) of the last configuration solved or set."""
        return arm_module.tool_pose(self.data, self.site)

    def jacobian(self) -> np.ndarray:
        """The tool's world-frame Jacobian (6, 7) of the last configuration solved or set."""
        return self._jac[:, self.dof_adr].copy()

    def check_reach(self, poses: np.ndarray) -> None:
        """Raise a one-line ``ValueError`` for poses (T, 6) farther than
        :data:`FAR_OUTSIDE_REACH` beyond the arm's longest reach (another frame or unit)."""
        distance = np.linalg.norm(np.asarray(poses)[:, :3] - self.shoulder, axis=1)
        far = np.flatnonzero(distance > self.longest_reach + FAR_OUTSIDE_REACH)
        if far.size:
            i = int(far[0])
            raise ValueError(
                f"poses: {far.size} pose(s) lie more than {FAR_OUTSIDE_REACH:g} m beyond the "
                f"arm's reach (first at pose {i}: {distance[i]:.2f} m from its shoulder, "
                f"reach {self.longest_reach:.2f} m): another frame or unit?"
            )

    def follow(self, poses: np.ndarray, start: np.ndarray | None = None) -> KinematicTrace:
        """Follow ``poses`` (T, 6) with warm-started IK: the first pose from ``start`` (or
        placed from the home posture, :data:`START_ITERATIONS`), each next one from the
        previous solution (:data:`FOLLOW_ITERATIONS`) as the controller moves: a step that
        would take a joint past its range is scaled down, the tool stops short."""
        poses = np.asarray(poses, dtype=float)
        n = len(poses)
        q_all, reached, jacobian = np.empty((n, 7)), np.empty((n, 6)), np.empty((n, 6, 7))
        rotations = euler_matrices(poses[:, 3:])
        q = self.home if start is None else np.asarray(start, dtype=float)
        for t in range(n):
            placing = t == 0 and start is None
            iterations = START_ITERATIONS if placing else FOLLOW_ITERATIONS
            q = self._iterate(poses[t, :3], rotations[t], q, iterations, redistribute=placing)
            q_all[t] = q
            reached[t] = self.tool_pose()
            jacobian[t] = self._jac[:, self.dof_adr]
        return KinematicTrace(q_all, pose_difference(poses, reached), jacobian)

    def penalty(
        self,
        poses: np.ndarray,
        dt: float,
        sigma_limit: tuple[float, float],
        sigma_reach: tuple[float, float] = DEFAULT_SIGMA_REACH_ARM,
        trace: KinematicTrace | None = None,
    ) -> np.ndarray:
        """:func:`kinematic_penalty` (T, 6) of ``poses`` (T, 6), following them unless
        ``trace`` is given."""
        trace = self.follow(poses) if trace is None else trace
        return kinematic_penalty(
            poses,
            trace,
            self.joint_range,
            self.max_velocity,
            self.max_accel,
            self.limits.joint_margin,
            dt,
            sigma_limit,
            sigma_reach,
        )


class ArmFollower:
    """:meth:`ArmKinematics.follow` one pose at a time, and the arm's terms of each step as
    soon as its next pose is known (the same numbers as :meth:`ArmKinematics.penalty` on the
    whole sequence).

    Args:
        kinematics: the arm's model.
        dt: step period (s).
        sigma_limit, sigma_reach: the scales of :func:`kinematic_penalty` (m, rad).
    """

    def __init__(
        self,
        kinematics: ArmKinematics,
        dt: float,
        sigma_limit: tuple[float, float],
        sigma_reach: tuple[float, float] = DEFAULT_SIGMA_REACH_ARM,
    ) -> None:
        self.kinematics, self.dt = kinematics, dt
        self.sigma_limit, self.sigma_reach = sigma_limit, sigma_reach
        self.reset()

    def reset(self) -> None:
        """Start a new sequence (the next pose is placed from the home posture)."""
        self._rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def push(self, pose: np.ndarray) -> None:
        """Follow the next pose (6,) (m, rad) from the previous one's configuration."""
        k = self.kinematics
        pose = np.asarray(pose, dtype=float)
        k.check_reach(pose[None])
        start = self._rows[-1][1] if self._rows else None
        trace = k.follow(pose[None], start)
        self._rows = [*self._rows[-2:], (pose, trace.q[0], trace.residual[0], trace.jacobian[0])]

    def step_penalty(self, last: bool = False) -> np.ndarray:
        """The arm's terms (6,) of the step from the second-last pushed pose to the last,
        after the one before (at rest before the first); ``last=True``: of the last pose's
        step, the demonstrator at rest after it."""
        rows = self._rows
        if not rows or (len(rows) == 1 and not last):
            raise ValueError("the step needs the poses before and after it")
        if last:
            window = [rows[-2] if len(rows) > 1 else rows[-1], rows[-1], rows[-1]]
        else:
            window = [rows[-3] if len(rows) > 2 else rows[-2], rows[-2], rows[-1]]
        poses = np.array([r[0] for r in window])
        trace = KinematicTrace(
            np.array([r[1] for r in window]),
            np.array([r[2] for r in window]),
            np.array([r[3] for r in window]),
        )
        k = self.kinematics
        return kinematic_penalty(
            poses,
            trace,
            k.joint_range,
            k.max_velocity,
            k.max_accel,
            k.limits.joint_margin,
            self.dt,
            self.sigma_limit,
            self.sigma_reach,
        )[1]
