"""The v1 task envs: the v0 tasks with a Franka Emika Panda holding the peg.

``fabco/PegInsertionArm-v0`` and ``fabco/CircleTracingArm-v0`` keep the v0 tasks' observation
(the tool pose), action (a target tool twist), reward, ``info``, success rules and demonstration
mode; the task classes are reused as they are (:class:`ArmTaskMixin` replaces only the robot).
What changes is the robot: a 7-DOF arm (:mod:`fabco_envs.arm`) whose reach is not a box,
whose attainable tool speed depends on its configuration, and which stops at its joint
limits, slows near singularities and keeps its links off the table and the obstacles.

``info`` adds, each step:

- ``robot_fault``: ``""``, or with ``ArmLimits(on_limit="abort")`` the limit that ended the
  episode: ``cartesian_linear_velocity``, ``cartesian_angular_velocity``,
  ``cartesian_linear_acceleration``, ``cartesian_angular_acceleration`` (the command broke
  :class:`fabco_envs.RobotLimits`), ``joint_velocity:jointN``, ``joint_acceleration:jointN``,
  ``joint_position:jointN``, ``collision`` (the IK needed to break that joint-space limit)
  or ``joint_torque:jointN`` (a servo saturated, e.g. pushing against a contact);
- ``joint_limit_margin`` (rad): the smallest distance of a joint to its range's ends, and
  ``joint_nearest_limit``, that joint's name (``joint1`` .. ``joint7``);
- ``jacobian_min_singular_value``: the smallest singular value of the tool's (6, 7)
  Jacobian (0 at a singularity).

In ``mode="demonstration"`` the observation is the interface pose, as on v0; the arm is
placed by inverse kinematics as close to it as it reaches (for rendering and for the
obstacle-contact check, which looks at the arm's geometry).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import mujoco
import numpy as np

from fabco_envs import circle_tracing, peg_insertion
from fabco_envs.arm import (
    ARM_JOINTS,
    HOME_CONFIGURATION,
    TOOL_SITE,
    ArmController,
    ArmLimits,
    attach_arm,
    tool_pose,
)
from fabco_envs.circle_tracing import CircleTracingEnv
from fabco_envs.peg_insertion import PegInsertionEnv
from fabco_envs.robot import limit_twist, wrap_angle
from fabco_envs.task_env import ASSETS, CHECKS_PER_STEP
from fabco_envs.tasks import register_task

REACH_TOLERANCE = 1e-3
"""A start pose counts as reachable when the IK puts the tool within this distance (m)."""
ROBOT_VOLUME_MARGIN = 0.1
"""How far (m) past the workspace the arm's tool goes in robot data: the random references
stay in the workspace, and the arm, which has no box-shaped reach, overshoots a reference
that stops at its edge by its braking distance at the Cartesian acceleration limit (31 mm from
0.25 m/s at 1 m/s^2) plus its tracking lag; 0.1 m bounds both."""


class ArmTaskMixin:
    """Replaces the v0 floating tool of a :class:`fabco_envs.task_env.FabcoTaskEnv` by the arm.

    Put it before the task class: ``class PegInsertionArmEnv(ArmTaskMixin, PegInsertionEnv)``.
    Extra keyword argument: ``arm_limits`` (:class:`fabco_envs.ArmLimits`). ``robot_limits``
    keeps its v0 meaning for the Cartesian rate limits (speed and acceleration caps); its
    ``lag``, reach box and force/torque fields belong to the v0 robot and are not used.
    """

    arm_base_pos: tuple[float, float, float] = (0.0, 0.5, 0.0)
    """Where the arm's base stands (m): 0.5 m behind the task's centre, on the table."""
    arm_base_yaw: float = -math.pi / 2
    """The base faces -y, towards the task (and the front camera)."""

    def __init__(self, *args: Any, arm_limits: ArmLimits | None = None, **kwargs: Any) -> None:
        if arm_limits is not None and not isinstance(arm_limits, ArmLimits):
            raise TypeError(f"arm_limits must be an ArmLimits, got {type(arm_limits).__name__}")
        self.arm_limits = arm_limits if arm_limits is not None else ArmLimits()
        self._fault = ""
        super().__init__(*args, **kwargs)

    # ----------------------------------------------------------------- set-up
    def _scene_spec(self) -> mujoco.MjSpec:
        scene = mujoco.MjSpec.from_file(str(ASSETS / self.scene_file))
        scene.delete(scene.body("peg"))
        for actuator in list(scene.actuators):
            scene.delete(actuator)
        attach_arm(scene, self.arm_base_pos, self.arm_base_yaw)
        return scene

    def _configure_robot(self) -> None:
        model, limits = self.model, self.arm_limits
        self._qpos_adr = np.array([model.joint(n).qposadr[0] for n in ARM_JOINTS])
        self._dof_adr = np.array([model.joint(n).dofadr[0] for n in ARM_JOINTS])
        self._tool_id = model.site(TOOL_SITE).id
        avoid = ("table", *self.obstacle_geom_names())
        self.controller = ArmController(model, limits, avoid, self.dt)
        self.joint_range = self.controller.joint_range
        home, _ = self.controller.solve_pose(
            self.data, self._nominal_pose(), np.array(HOME_CONFIGURATION)
        )
        self.controller.set_posture(home)
        self._home = home
        # Critically damped servos at the home posture: kv = 2 sqrt(kp * M_ii).
        self.data.qpos[self._qpos_adr] = home
        mujoco.mj_forward(model, self.data)
        inertia = np.empty((model.nv, model.nv))
        mujoco.mj_fullM(model, self.data, inertia)
        kp = np.array(limits.servo_stiffness)
        kv = 2.0 * np.sqrt(kp * np.diag(inertia)[self._dof_adr])
        for i, name in enumerate(ARM_JOINTS):
            pos, vel = model.actuator(name + "/position").id, model.actuator(name + "/velocity").id
            model.actuator_gainprm[pos, 0] = kp[i]
            model.actuator_biasprm[pos, 1] = -kp[i]
            model.actuator_gainprm[vel, 0] = kv[i]
            model.actuator_biasprm[vel, 2] = -kv[i]
            lo, hi = self.joint_range[i]
            model.actuator_actrange[pos] = (lo, hi)
            model.jnt_actfrcrange[model.joint(name).id] = (
                -limits.max_joint_torque[i],
                limits.max_joint_torque[i],
            )
        self._torque_limit = np.array(limits.max_joint_torque)
        self._position_actuators = np.array(
            [model.actuator(n + "/position").id for n in ARM_JOINTS]
        )
        self._velocity_actuators = np.array(
            [model.actuator(n + "/velocity").id for n in ARM_JOINTS]
        )
        self._act_adr = model.actuator_actadr[self._position_actuators]

    @classmethod
    def robot_volume(cls, limits: Any) -> np.ndarray:
        """The box (2, 3) the arm's tool positions lie in (m): the workspace grown by
        :data:`ROBOT_VOLUME_MARGIN` on every side. The arm's reach is not a box, so the reach
        box of ``limits`` (a field of the v0 robot) does not apply."""
        low = np.asarray(cls.workspace_low, dtype=float) - ROBOT_VOLUME_MARGIN
        high = np.asarray(cls.workspace_high, dtype=float) + ROBOT_VOLUME_MARGIN
        return np.array([low, high])

    def _nominal_pose(self) -> np.ndarray:
        """The pose the arm's home posture is solved for: the workspace's centre, peg down."""
        centre = (np.asarray(self.workspace_low) + np.asarray(self.workspace_high)) / 2
        return np.concatenate([centre, np.zeros(3)])

    # ----------------------------------------------------------------- state
    @property
    def joint_positions(self) -> np.ndarray:
        """The arm's joint angles (7,), rad."""
        return self.data.qpos[self._qpos_adr].copy()

    @property
    def joint_velocities(self) -> np.ndarray:
        """The arm's joint velocities (7,), rad/s."""
        return self.data.qvel[self._dof_adr].copy()

    def _read_pose(self) -> None:
        self._pose = tool_pose(self.data, self._tool_id)

    def reachable(self, pose: np.ndarray) -> bool:
        """Whether the arm can start with its tool at ``pose`` (6,): the IK from the home
        posture gets within :data:`REACH_TOLERANCE` of it."""
        _, error = self.controller.solve_pose(self.data, np.asarray(pose, dtype=float), self._home)
        return error <= REACH_TOLERANCE

    def _check_start_reachable(self, pose: np.ndarray) -> None:
        """The arm's reach is not a box: a start pose it cannot reach is refused when the IK
        places the arm there (:meth:`_set_pose`)."""

    def _set_pose(self, pose: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Place the arm by IK with the tool at ``pose``; the observation becomes ``pose`` in
        demonstration mode and the tool's pose in robot mode."""
        data = self.data
        resetting = velocity is None
        start = self._home if resetting else data.qpos[self._qpos_adr]
        q, error = self.controller.solve_pose(
            data, pose, start, iterations=200 if resetting else 50
        )
        if resetting and self.mode == "robot" and error > REACH_TOLERANCE:
            raise ValueError(
                f"options['initial_pose'] {np.round(pose, 3).tolist()} is outside the arm's "
                f"reach: the closest tool position is {error * 1000:.1f} mm away"
            )
        previous = data.qpos[self._qpos_adr].copy()
        data.qpos[self._qpos_adr] = q
        data.qvel[:] = 0.0
        if not resetting:
            data.qvel[self._dof_adr] = (q - previous) / self.dt
        data.act[self._act_adr] = q
        data.ctrl[:] = 0.0
        mujoco.mj_kinematics(self.model, data)
        self.controller.reset(data)
        if self.mode == "demonstration":
            self._pose = np.array(pose, dtype=float)
            self._pose[3:] = wrap_angle(self._pose[3:])
        else:
            self._read_pose()

    # ----------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._fault = ""
        # What the IK needed for the last command, without the limits (abort mode's checks).
        self._free = np.zeros(self.model.nv)
        return super().reset(seed=seed, options=options)

    def _robot_step(self, twist: np.ndarray) -> None:
        limits, dt = self.robot_limits, self.dt
        model, data, controller = self.model, self.data, self.controller
        controller.update(data.qpos)
        feedback = controller.tracking_feedback()
        velocity = np.zeros(model.nv)
        caps = (limits.max_linear_speed, limits.max_angular_speed)
        if self.arm_limits.on_limit == "abort":
            # libfranka's checks apply to what the user commands, not to the feedback.
            self._fault = _cartesian_fault(twist, self._command, limits, dt)
            if not self._fault:
                executed = _cap_norms(twist + feedback, caps)
                velocity = controller.joint_velocities(executed)
                free = controller.joint_velocities(executed, with_limits=False)
                self._fault = controller.violated_limit(data.qpos, free, self._free) or ""
                self._free = free
            if self._fault:
                velocity[:] = 0.0
                twist = np.zeros(6)
            slow = controller.chord_scale(velocity, caps)
            velocity = slow * velocity
            self._command = twist
            controller.advance(slow * twist)
        else:
            self._command = limit_twist(twist + feedback, self._command, limits, dt)
            velocity, scale = controller.scaled_velocities(self._command, caps)
            # The tool's actual motion over the step, not only the IK's twist, keeps the caps.
            slow = controller.chord_scale(velocity, caps)
            velocity, scale = slow * velocity, slow * scale
            velocity, kept = controller.limit_acceleration(velocity)
            if kept < 1.0:
                # The joints could not change their velocities that fast: the blend keeps the
                # speed caps too, and the command goes on from the share of it the blend makes.
                velocity = controller.chord_scale(velocity, caps) * velocity
                scale = min(scale, controller.command_share(velocity, self._command, caps))
            controller.advance(scale * (self._command - feedback))
            # The rate limiter continues from what was executed: a command held back by a
            # limit ramps up again from there instead of jumping back to full speed.
            self._command = scale * self._command
        controller.previous_velocity = velocity
        joint_velocity = velocity[self._dof_adr]
        # The servo setpoint restarts at the measured joints: its lead stays within one step.
        data.act[self._act_adr] = data.qpos[self._qpos_adr]
        data.ctrl[self._position_actuators] = joint_velocity
        data.ctrl[self._velocity_actuators] = joint_velocity
        substeps = self.frame_skip // CHECKS_PER_STEP
        tool = data.site_xpos[self._tool_id]
        for _ in range(CHECKS_PER_STEP):
            mujoco.mj_step(model, data, nstep=substeps)
            self._violated = self._violated or self.outside_workspace(tool.tolist())
            self._contact = self._contact or self._touching_obstacle()
            if self.arm_limits.on_limit == "abort" and not self._fault:
                torque = np.abs(data.qfrc_actuator[self._dof_adr])
                saturated = np.flatnonzero(torque >= self._torque_limit * 0.999)
                if saturated.size:
                    self._fault = f"joint_torque:{ARM_JOINTS[saturated[0]].rsplit('_', 1)[-1]}"
        mujoco.mj_kinematics(model, data)
        self._read_pose()

    def _update_task(self) -> tuple[bool, bool]:
        success, terminated = super()._update_task()
        if self._fault:
            return False, True
        return success, terminated

    def _info(self, success: bool) -> dict[str, Any]:
        margin, joint, sigma = self.controller.diagnostics(self.data)
        return {
            **super()._info(success),
            "robot_fault": self._fault,
            "joint_limit_margin": margin,
            "joint_nearest_limit": joint,
            "jacobian_min_singular_value": sigma,
        }


def _cap_norms(twist: np.ndarray, caps: tuple[float, float]) -> np.ndarray:
    out = twist.copy()
    for part, cap in ((slice(0, 3), caps[0]), (slice(3, 6), caps[1])):
        norm = float(np.linalg.norm(out[part]))
        if norm > cap:
            out[part] *= cap / norm
    return out


def _cartesian_fault(twist: np.ndarray, previous: np.ndarray, limits: Any, dt: float) -> str:
    """The Cartesian rate limit a commanded twist breaks (libfranka's checks), or ``""``."""
    tolerance = 1.0 + 1e-9
    for part, name, speed, accel in (
        (slice(0, 3), "linear", limits.max_linear_speed, limits.max_linear_accel),
        (slice(3, 6), "angular", limits.max_angular_speed, limits.max_angular_accel),
    ):
        if np.linalg.norm(twist[part]) > speed * tolerance:
            return f"cartesian_{name}_velocity"
        if np.linalg.norm(twist[part] - previous[part]) > accel * dt * tolerance:
            return f"cartesian_{name}_acceleration"
    return ""


class PegInsertionArmEnv(ArmTaskMixin, PegInsertionEnv):
    """``fabco/PegInsertionArm-v0``: :class:`fabco_envs.PegInsertionEnv` with the Franka arm.

    Same observation, action, reward, success, termination and options as v0, plus
    ``arm_limits`` and the ``info`` entries of :mod:`fabco_envs.arm_task_env`; the episode
    also terminates on a ``robot_fault``. The arm's base stands 0.5 m behind the wall's
    centre (y = +0.5 m), facing the task.
    """

    task_id = "fabco/PegInsertionArm-v0"


class CircleTracingArmEnv(ArmTaskMixin, CircleTracingEnv):
    """``fabco/CircleTracingArm-v0``: :class:`fabco_envs.CircleTracingEnv` with the Franka arm.

    Same observation, action, reward, success, termination and options as v0, plus
    ``arm_limits`` and the ``info`` entries of :mod:`fabco_envs.arm_task_env`. The arm's base
    stands 0.5 m behind the circle's centre (y = +0.5 m), facing the task.
    """

    task_id = "fabco/CircleTracingArm-v0"


# The v1 tasks are the v0 tasks (same text, references, scripted demonstrations, robot-data
# set-up and figures) with the arm; their own names and seed codes keep them apart, and the
# same simulated people demonstrate them (the arm changes what is feasible, not how people
# move).
ARM_RESPONSE_TIME_CONSTANT = 0.0
"""The arm's response from a commanded twist to motion, as one first-order lag (s): none. Its
controller has no command lag (the robot limits' ``lag`` is the v0 robot's): a one-lag model
of the tool's steps in v1 robot data fits best with no lag, not with the v0 robot's."""
PEG_ARM_SPEC = register_task(
    dataclasses.replace(
        peg_insertion.SPEC,
        name="peg_arm",
        env_id=PegInsertionArmEnv.task_id,
        entry_point="fabco_envs.arm_task_env:PegInsertionArmEnv",
        seed_code=101,
        subjects_of=peg_insertion.SPEC.name,
        estimator="kinematic",
        response_time_constant=ARM_RESPONSE_TIME_CONSTANT,
    )
)
CIRCLE_ARM_SPEC = register_task(
    dataclasses.replace(
        circle_tracing.SPEC,
        name="circle_arm",
        env_id=CircleTracingArmEnv.task_id,
        entry_point="fabco_envs.arm_task_env:CircleTracingArmEnv",
        seed_code=102,
        subjects_of=circle_tracing.SPEC.name,
        estimator="kinematic",
        response_time_constant=ARM_RESPONSE_TIME_CONSTANT,
    )
)
