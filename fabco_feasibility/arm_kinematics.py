"""Feasibility that knows the arm: its kinematics, its joint limits and its reach.

The box and norm priors of :mod:`fabco_feasibility.robot_prior` are true for the floating v0
robot and false for an arm, whose reach is not a box and whose attainable tool speed depends
on its configuration. For the v1 envs the demonstrated pose sequence is followed with the
arm's own model (:class:`ArmKinematics`: the Franka of :mod:`fabco_envs.arm`, placed as the
env places it), by warm-started inverse kinematics under the controller's joint-range
constraint, and every step is scored from what the arm would need (pure functions below).
Many sequences are followed together (:meth:`ArmKinematics.follow_many`: one batched IK
update per time step for all of them, the batch's kinematics from
:mod:`fabco_feasibility.arm_chain`), and scored together (:meth:`ArmKinematics.penalty_many`).

For step t (the transition ``p_t -> p_{t+1}``; the demonstrator at rest before the first and
after the last pose), with ``q_t`` the joint configuration the IK follows to ``p_t``,
``J_t`` the tool's (6, 7) world-frame Jacobian there and ``xi_t`` the demonstrated tool
twist (``(p_{t+1} - p_t) / dt`` for the position, ``log(R_{t+1} R_t^T) / dt`` for the
rotation, world frame):

- **joint velocity** (:func:`joint_rates`, :func:`rate_bounds`, :func:`self_motion_scale`):
  ``a_t = J_t^T (J_t J_t^T + mu^2 I)^-1 xi_t``, the least-norm joint velocity the
  controller's QP picks while no limit binds; with ``n_t`` the arm's self-motion (the null
  direction of ``J_t``, :func:`null_directions`), the largest share of the step the joints
  allow is

      s^v_t = max { s in [0, 1] : exists lambda, lo_t <= s a_t + lambda n_t <= hi_t }

  where ``hi`` / ``-lo`` are the joint's speed limit, lowered towards that end of its range
  to the controller's ``LIMIT_GAIN * room / dt`` (:data:`fabco_envs.arm.LIMIT_GAIN`), grown
  by ``slack``: where one joint's cap binds, the self-motion takes over as the controller's
  QP lets it. The step's joint rates are ``qdot_t = a_t + (lambda* / s^v_t) n_t`` (``a_t``
  wherever it fits). Near a singularity ``a`` grows without bound and ``s^v`` falls to 0:
  this is the twist the arm can reach at that configuration.
- **joint acceleration** (:func:`acceleration_scale`): with ``qdot_{-1} = 0``,

      s^a_t = min(1, min_i  amax_i dt (1 + slack) / |qdot_{t,i} - qdot_{t-1,i}|)

  with the arm's joint acceleration limits ``amax`` (Franka's published ones,
  :attr:`fabco_envs.arm.ArmLimits.max_joint_acceleration`, which the env's controller holds).
- **reach** (:func:`reach_excess_pose`): ``rho_{t,d} = max(0, |p_{t+1,d} - FK(q_{t+1})_d| -
  tol_d)``: how far the next pose lies from the closest pose the IK reaches (joint ranges
  enforced, so a motion that needs a joint past its limit, or an orientation the arm cannot
  take there, shows up here), past 1 mm / 10 mrad.

The parts of the step the arm cannot make, per pose component d (m or rad per step):

    u_{t,d} = (1 - s^v_t) |Delta p_{t,d}| + (1 - s^a_t) |Delta p_{t,d} - Delta p_{t-1,d}|

with ``Delta p_t = p_{t+1} - p_t`` (angles wrapped), and the estimator
(``estimator="kinematic"`` of :class:`fabco_dynamics.models.DynamicsModels`) is

    f_{t,d} = exp(-e_{t,d}/sigma_{f,d} - v_{t,d}/sigma_limit - u_{t,d}/sigma_limit
                  - rho_{t,d}/sigma_reach)
    f_t = min_d f_{t,d}

with ``e`` the IDM -> FDM error and ``v`` the Cartesian rate-limit excess of the ``"fabco"``
estimator (the controller's rate limiter is part of the arm), sigma_limit = 2 mm / 10 mrad
and sigma_reach = 2 mm / 10 mrad per step. The IDM still labels the actions.

The arm is redundant, so the configuration that follows a pose sequence depends on where it
starts: the first pose is placed exactly as the env's reset places the arm (mink's QP from
the env's home posture, :mod:`fabco_feasibility.arm_placement`), and from there the damped
least-norm steps stay with the simulated arm's (``docs/arm_feasibility.md`` gives the
measured agreement on held-out robot episodes).

What the model does not know: the controller's collision avoidance (links against the table
and the obstacles) and its joint-velocity constraints are not part of the IK here (the
velocities are scored, not enforced), and the IK follows one configuration (the warm-started
one, as the controller does); another branch of the redundant arm may reach a pose this one
does not.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from fabco_envs.arm import (
    ARM_JOINTS,
    HOME_CONFIGURATION,
    TOOL_SITE,
    ArmController,
    ArmLimits,
    attach_arm,
)
from fabco_envs.robot_identity import (
    is_arm_task,
)
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_feasibility import arm_placement
from fabco_feasibility.arm_chain import (
    ChainPose,
    KinematicChain,
    euler_matrices,
    matrix_eulers,
    rotation_vectors,
)
from fabco_feasibility.arm_scores import (
    KinematicTrace,
    damped_least_squares,
    kinematic_penalty,
)
from fabco_feasibility.scores import POSE_DIM, pose_difference

DEFAULT_SIGMA_REACH_ARM = (0.002, 0.01)
"""Scales (m, rad) on which the distance to the closest reached pose lowers f_{t,d}."""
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
"""IK iterations of :meth:`ArmKinematics.solve` (any configuration that reaches the pose)."""
_CONVERGED = np.repeat(IK_CONVERGED, 3)
MUJOCO_BATCH = 8
"""From this many configurations on, forward kinematics come from the numpy chain (one pass
for the batch) rather than MuJoCo's (one call per configuration, cheaper for a few)."""
FAR_OUTSIDE_REACH = 0.5
"""Poses this far (m) beyond the arm's longest reach are refused as input errors (another
frame or unit), not scored."""


def _gauss_newton(jacobian: np.ndarray, error: np.ndarray) -> np.ndarray:
    """``clip(J^T (J J^T + lambda^2 I)^-1 e, +-IK_MAX_STEP)`` (n, 7) for Jacobians (n, 6, 7)
    and residuals (n, 6) (:data:`IK_DAMPING`, :data:`IK_MAX_STEP`)."""
    return np.clip(damped_least_squares(jacobian, error, IK_DAMPING), -IK_MAX_STEP, IK_MAX_STEP)


class ArmKinematics:
    """The v1 arm's kinematic model for a task: forward kinematics, Jacobian and IK.

    Built like the env builds its arm (:func:`fabco_envs.arm.attach_arm` at the env class's
    ``arm_base_pos`` / ``arm_base_yaw``) in an empty scene: kinematics only, no contacts.
    The IK works on a batch of configurations at once (:meth:`follow_many` follows many pose
    sequences together); forward kinematics come from MuJoCo for a few configurations and from
    the model's own kinematic tree in numpy (:class:`fabco_feasibility.arm_chain.KinematicChain`,
    the same numbers to ~1e-15) for larger batches.

    Args:
        task: a v1 task's spec, id or short name.
        arm_limits: the arm's limits (joint ranges, speed limits, margin); default Franka's.
    """

    def __init__(self, task: TaskSpec | str, arm_limits: ArmLimits | None = None) -> None:
        spec = task_spec(task)
        if not is_arm_task(spec):
            raise ValueError(
                f"{spec.env_id} has no arm: the kinematic estimator is for the v1 envs"
            )
        env_class = spec.env_class
        self.limits = arm_limits or ArmLimits()
        scene = mujoco.MjSpec()
        attach_arm(scene, env_class.arm_base_pos, env_class.arm_base_yaw)
        self.model = scene.compile()
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site(TOOL_SITE).id
        self.chain = KinematicChain(self.model, self.site, ARM_JOINTS)
        self.qpos_adr = np.array([self.model.joint(n).qposadr[0] for n in ARM_JOINTS])
        self.dof_adr = np.array([self.model.joint(n).dofadr[0] for n in ARM_JOINTS])
        self.joint_range = np.array(
            self.limits.joint_range
            if self.limits.joint_range is not None
            else [self.model.jnt_range[self.model.joint(n).id] for n in ARM_JOINTS]
        )
        self.max_velocity = np.array(self.limits.max_joint_velocity)
        self.max_accel = np.array(self.limits.max_joint_acceleration)
        margin = self.limits.joint_margin
        self._low, self._high = self.joint_range[:, 0] + margin, self.joint_range[:, 1] - margin
        self._jac = np.zeros((6, self.model.nv))
        low, high = env_class.workspace_low, env_class.workspace_high
        centre = np.concatenate([(np.asarray(low) + np.asarray(high)) / 2, np.zeros(3)])
        # The env's home posture, solved as the env solves it (mink, from Franka's posture),
        # and the env's placement from there (its posture pull is to that home).
        self._placer = ArmController(
            self.model, dataclasses.replace(self.limits, collision_avoidance=False), (), 0.05
        )
        self.home, _ = self._placer.solve_pose(self.data, centre, np.array(HOME_CONFIGURATION))
        self._placer.set_posture(self.home)
        self.shoulder, self.longest_reach = self._reach_sphere()
        self._last = self.forward_kinematics(self.home[None])

    def _reach_sphere(self) -> tuple[np.ndarray, float]:
        """Joint 2's anchor (the shoulder) and an upper bound (m) on the tool's distance from
        it: the sum of the distances between successive joint anchors and to the tool."""
        self.data.qpos[self.qpos_adr] = self.home
        mujoco.mj_kinematics(self.model, self.data)
        anchors = [self.data.xanchor[self.model.joint(n).id].copy() for n in ARM_JOINTS[1:]]
        points = [*anchors, self.data.site_xpos[self.site].copy()]
        length = sum(float(np.linalg.norm(b - a)) for a, b in zip(points, points[1:], strict=False))
        return anchors[0], length

    def forward_kinematics(self, q: np.ndarray) -> ChainPose:
        """Tool site pose and Jacobian of configurations ``q`` (B, 7) (rad): MuJoCo's own
        ``mj_kinematics`` / ``mj_jacSite`` below :data:`MUJOCO_BATCH` configurations (less
        per-call cost), else :class:`fabco_feasibility.arm_chain.KinematicChain`."""
        q = np.asarray(q, dtype=float)
        if len(q) >= MUJOCO_BATCH:
            return self.chain.forward(q)
        n = len(q)
        position, rotation, jacobian = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 6, 7))
        model, data, site, jac = self.model, self.data, self.site, self._jac
        for i in range(n):
            data.qpos[self.qpos_adr] = q[i]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            mujoco.mj_jacSite(model, data, jac[:3], jac[3:], site)
            position[i] = data.site_xpos[site]
            rotation[i] = data.site_xmat[site].reshape(3, 3)
            jacobian[i] = jac[:, self.dof_adr]
        return ChainPose(position, rotation, jacobian)

    def _step(
        self, jacobian: np.ndarray, error: np.ndarray, q: np.ndarray, redistribute: bool
    ) -> np.ndarray:
        """One damped Gauss-Newton step (n, 7) per row: ``dq = J^T (J J^T + lambda^2 I)^-1 e``
        clipped to :data:`IK_MAX_STEP`, with the joint-range handling of :meth:`_iterate`."""
        step = _gauss_newton(jacobian, error)
        moved = q + step
        blocked = (moved < self._low) | (moved > self._high)
        hit = np.flatnonzero(blocked.any(axis=1))
        if not hit.size:
            return step
        if not redistribute:
            # Scale the step down until no joint passes its range (the controller's scaling).
            part, q_hit = step[hit], q[hit]
            room = np.where(part > 0, self._high - q_hit, q_hit - self._low)
            share = np.maximum(room, 0.0) / np.maximum(np.abs(part), 1e-12)
            step[hit] = part * np.minimum(1.0, share.min(axis=1))[:, None]
            return step
        # A joint at its range's end drops out, the others take over (twice more at most).
        free = np.ones(q.shape)
        for _pass in range(2):
            free[hit] = np.where(blocked[hit], 0.0, free[hit])
            part = _gauss_newton(jacobian[hit] * free[hit, None, :], error[hit])
            step[hit] = part
            moved = q[hit] + part
            blocked_hit = ((moved < self._low) | (moved > self._high)) & (free[hit] > 0)
            again = blocked_hit.any(axis=1)
            if not again.any():
                break
            blocked[hit] = blocked_hit
            hit = hit[again]
        return step

    def _iterate(
        self,
        position: np.ndarray,
        rotation: np.ndarray,
        q: np.ndarray,
        iterations: int,
        redistribute: bool = True,
        reached: ChainPose | None = None,
    ) -> tuple[np.ndarray, ChainPose]:
        """Damped Gauss-Newton steps for B configurations ``q`` (B, 7) towards the tool poses
        ``position`` (B, 3), ``rotation`` (B, 3, 3) within the joint ranges; each row stops
        once its residual is below :data:`IK_CONVERGED`. Returns the configurations and their
        forward kinematics; ``reached``: the forward kinematics of ``q``, if known.

        ``redistribute``: a joint at its range's end drops out of the next solve and the
        others take over (any configuration that reaches the pose, :meth:`solve`). Otherwise
        each step is scaled down until no joint passes its range (as the arm's controller
        scales a command whose motion would pass a joint limit): the tool stops short along
        the step and the shortfall stays in the residual.
        """
        q = np.array(q, dtype=float)
        now = self.forward_kinematics(q) if reached is None else reached
        # While every row is still iterating the arrays are used whole (no indexing); once
        # some have converged, the others go on as ``rows`` and their results land in ``out``.
        out: ChainPose | None = None
        rows: np.ndarray | None = None
        for _ in range(iterations):
            goal = (position, rotation) if rows is None else (position[rows], rotation[rows])
            angular = rotation_vectors(goal[1] @ np.swapaxes(now.rotation, 1, 2))
            error = np.concatenate([goal[0] - now.position, angular], axis=1)
            going = (np.abs(error) >= _CONVERGED).any(axis=1)
            jacobian = now.jacobian
            if not going.all():
                if not going.any():
                    break
                if out is None:
                    out = ChainPose(now.position.copy(), now.rotation.copy(), now.jacobian.copy())
                    rows = np.arange(len(q))
                rows, error, jacobian = rows[going], error[going], jacobian[going]
            q_rows = q if rows is None else q[rows]
            q_rows = np.clip(
                q_rows + self._step(jacobian, error, q_rows, redistribute), self._low, self._high
            )
            now = self.forward_kinematics(q_rows)
            if rows is None:
                q = q_rows
            else:
                q[rows] = q_rows
                out.position[rows], out.rotation[rows], out.jacobian[rows] = (
                    now.position,
                    now.rotation,
                    now.jacobian,
                )
        return q, now if out is None else out

    def solve(
        self, pose: np.ndarray, start: np.ndarray, iterations: int = START_ITERATIONS
    ) -> tuple[np.ndarray, np.ndarray]:
        """Joint configuration (7,) putting the tool at ``pose`` (6,) from ``start`` (7,),
        and the residual ``pose - FK(q)`` (6,) (m, rad)."""
        q, residual = self.solve_many(np.asarray(pose)[None], np.asarray(start)[None], iterations)
        return q[0], residual[0]

    def solve_many(
        self, poses: np.ndarray, starts: np.ndarray, iterations: int = START_ITERATIONS
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`solve` for poses (B, 6) from starts (B, 7) at once (any joint at a range's
        end handing over to the others): configurations (B, 7) and residuals (B, 6). The
        last row is the configuration :meth:`tool_pose` and :meth:`jacobian` then describe."""
        poses = np.asarray(poses, dtype=float)
        q, reached = self._iterate(
            poses[:, :3], euler_matrices(poses[:, 3:]), np.asarray(starts, dtype=float), iterations
        )
        self._last = ChainPose(reached.position[-1:], reached.rotation[-1:], reached.jacobian[-1:])
        tool = np.concatenate([reached.position, matrix_eulers(reached.rotation)], axis=1)
        return q, pose_difference(poses, tool)

    def tool_pose(self) -> np.ndarray:
        """The tool pose (6,) of the last configuration solved."""
        return np.concatenate([self._last.position[0], matrix_eulers(self._last.rotation)[0]])

    def jacobian(self) -> np.ndarray:
        """The tool's world-frame Jacobian (6, 7) of the last configuration solved."""
        return self._last.jacobian[0].copy()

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
        """:meth:`follow_many` of one pose sequence (T, 6)."""
        return self.follow_many([poses], None if start is None else [start])[0]

    def follow_many(
        self,
        sequences: Sequence[np.ndarray],
        starts: Sequence[np.ndarray | None] | None = None,
    ) -> list[KinematicTrace]:
        """Follow each pose sequence (T_i, 6) of ``sequences`` with warm-started IK, all at
        once: at each time step one batched IK update for every sequence still running.

        A sequence's first pose is reached from its ``starts`` entry (7,), or placed as the
        env's reset places the arm when that is None (:meth:`place`); each next one from
        the previous solution (:data:`FOLLOW_ITERATIONS`) as the controller moves: a step that
        would take a joint past its range is scaled down, the tool stops short. Each trace is
        what following its sequence alone gives.
        """
        poses = [np.asarray(p, dtype=float).reshape(-1, POSE_DIM) for p in sequences]
        starts = [None] * len(poses) if starts is None else list(starts)
        if len(starts) != len(poses):
            raise ValueError(f"{len(starts)} starts for {len(poses)} sequences")
        lengths = np.array([len(p) for p in poses], dtype=int)
        order = np.argsort(-lengths, kind="stable")
        n, longest = len(poses), int(lengths.max(initial=0))
        target = np.zeros((n, longest, POSE_DIM))
        for row, i in enumerate(order):
            target[row, : lengths[i]] = poses[i]
        rotations = euler_matrices(target[..., 3:].reshape(-1, 3)).reshape(n, longest, 3, 3)
        q_all = np.empty((n, longest, 7))
        position, rotation = np.empty((n, longest, 3)), np.empty((n, longest, 3, 3))
        jacobian = np.empty((n, longest, 6, 7))
        q = np.array([self.home if starts[i] is None else starts[i] for i in order], dtype=float)
        reached: ChainPose | None = None
        for t in range(longest):
            running = int((lengths > t).sum())
            q = q[:running]
            if t == 0:
                placed = np.array([starts[i] is None for i in order[:running]])
                q, reached = self._first_poses(
                    target[:running, 0], rotations[:running, 0], q, placed
                )
            else:
                reached = ChainPose(
                    reached.position[:running],
                    reached.rotation[:running],
                    reached.jacobian[:running],
                )
                q, reached = self._iterate(
                    target[:running, t, :3],
                    rotations[:running, t],
                    q,
                    FOLLOW_ITERATIONS,
                    redistribute=False,
                    reached=reached,
                )
            q_all[:running, t] = q
            position[:running, t], rotation[:running, t] = reached.position, reached.rotation
            jacobian[:running, t] = reached.jacobian
        traces: list[KinematicTrace | None] = [None] * n
        for row, i in enumerate(order):
            size = lengths[i]
            tool = np.concatenate(
                [position[row, :size], matrix_eulers(rotation[row, :size])], axis=1
            )
            traces[i] = KinematicTrace(
                q_all[row, :size], pose_difference(poses[i], tool), jacobian[row, :size]
            )
        return traces

    def place(self, poses: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, ChainPose]:
        """Configurations (B, 7) placing the tool at ``poses`` (B, 6) (rotation matrices
        ``rotation`` (B, 3, 3)) as the env's reset places the arm
        (:func:`fabco_feasibility.arm_placement.place`), and their forward kinematics."""
        q = arm_placement.place(
            self.forward_kinematics,
            poses[:, :3],
            rotation,
            self.home,
            self._low,
            self._high,
            lambda row: self._placer.solve_pose(self.data, poses[row], self.home)[0],
        )
        return q, self.forward_kinematics(q)

    def _first_poses(
        self, target: np.ndarray, rotation: np.ndarray, q: np.ndarray, placed: np.ndarray
    ) -> tuple[np.ndarray, ChainPose]:
        """The first poses (n, 6): placed (rows ``placed``) or reached from ``q``."""
        out_q = np.empty_like(q)
        parts = []
        rows = np.flatnonzero(placed)
        if rows.size:
            out_q[rows], now = self.place(target[rows], rotation[rows])
            parts.append((rows, now))
        rows = np.flatnonzero(~placed)
        if rows.size:
            out_q[rows], now = self._iterate(
                target[rows, :3], rotation[rows], q[rows], FOLLOW_ITERATIONS, redistribute=False
            )
            parts.append((rows, now))
        position, rot, jac = (
            np.empty((len(q), 3)),
            np.empty((len(q), 3, 3)),
            np.empty((len(q), 6, 7)),
        )
        for rows, now in parts:
            position[rows], rot[rows], jac[rows] = now.position, now.rotation, now.jacobian
        return out_q, ChainPose(position, rot, jac)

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
        return self._penalty(poses, trace, dt, sigma_limit, sigma_reach)

    def _penalty(
        self,
        poses: np.ndarray,
        trace: KinematicTrace,
        dt: float,
        sigma_limit: tuple[float, float],
        sigma_reach: tuple[float, float],
        **options: np.ndarray,
    ) -> np.ndarray:
        """:func:`kinematic_penalty` with this arm's limits (``options``: its ``rotations``,
        ``first``)."""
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
            **options,
        )

    def penalty_many(
        self,
        sequences: Sequence[np.ndarray],
        traces: Sequence[KinematicTrace],
        dt: float,
        sigma_limit: tuple[float, float],
        sigma_reach: tuple[float, float] = DEFAULT_SIGMA_REACH_ARM,
    ) -> np.ndarray:
        """:meth:`penalty` of each sequence (T_i, 6) given its trace, in one pass: the rows
        of every sequence, end to end (sum T_i, 6)."""
        lengths = [len(p) for p in sequences]
        first = np.zeros(sum(lengths), dtype=bool)
        first[np.cumsum([0, *lengths[:-1]])] = True
        fields = ("q", "residual", "jacobian")
        joined = KinematicTrace(*(np.concatenate([getattr(t, f) for t in traces]) for f in fields))
        return self._penalty(
            np.concatenate(sequences), joined, dt, sigma_limit, sigma_reach, first=first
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
        self._rows: list[_FollowedPose] = []
        self._reached: ChainPose | None = None

    def push(self, pose: np.ndarray) -> None:
        """Follow the next pose (6,) (m, rad) from the previous one's configuration (the IK
        of :meth:`ArmKinematics.follow`, one pose: the same numbers)."""
        k = self.kinematics
        pose = np.asarray(pose, dtype=float)
        k.check_reach(pose[None])
        rotation = euler_matrices(pose[None, 3:])
        if self._rows:
            q, self._reached = k._iterate(
                pose[None, :3],
                rotation,
                self._rows[-1].q[None],
                FOLLOW_ITERATIONS,
                redistribute=False,
                reached=self._reached,
            )
        else:
            q, self._reached = k.place(pose[None], rotation)
        reached = self._reached
        tool = np.concatenate([reached.position[0], matrix_eulers(reached.rotation)[0]])
        row = _FollowedPose(
            pose, rotation[0], q[0], pose_difference(pose, tool), reached.jacobian[0]
        )
        self._rows = [*self._rows[-2:], row]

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
        trace = KinematicTrace(
            np.array([r.q for r in window]),
            np.array([r.residual for r in window]),
            np.array([r.jacobian for r in window]),
        )
        return self.kinematics._penalty(
            np.array([r.pose for r in window]),
            trace,
            self.dt,
            self.sigma_limit,
            self.sigma_reach,
            rotations=np.array([r.rotation for r in window]),
        )[1]


@dataclass(frozen=True)
class _FollowedPose:
    pose: np.ndarray
    rotation: np.ndarray
    q: np.ndarray
    residual: np.ndarray
    jacobian: np.ndarray
