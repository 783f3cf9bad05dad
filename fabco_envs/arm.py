"""The Franka Emika Panda arm of the v1 envs: its model, its limits and its controller.

The arm's MJCF and meshes are loaded from the installed Gymnasium-Robotics package
(``gymnasium_robotics/envs/assets/kitchen_franka/franka_assets``; Franka's model by Vikash
Kumar, Apache-2.0, with Franka's published joint limits); nothing is copied into this project.
:func:`attach_arm` adds it to a task scene with ``mujoco.MjSpec``: the fingers are fixed
closed on the peg's grasp block (a fixed grasp), the peg hangs below the hand, and the tool
site sits at the peg tip with its z axis along the peg, pointing up at the hand, so that the
nominal peg-down pose reads ``roll = pitch = yaw = 0`` as on the v0 robot.

Control (:class:`ArmController`), once per control step of ``dt``:

1. the commanded tool twist is rate limited as on v0 (:func:`fabco_envs.robot.limit_twist`);
2. mink's differential IK turns it into joint velocities: a QP that tracks the twist (the
   tool frame task), keeps a weak pull to the nominal posture (the arm has 7 joints for a
   6-D task), and respects the joint position and velocity limits and, with
   ``collision_avoidance=True``, a minimum distance between the arm's links and the table
   and the task's obstacles;
3. the joint velocities are slowed, if need be, until the tool's actual motion over the
   step (the forward kinematics, not the IK's first-order twist) keeps the Cartesian speed
   caps (:meth:`ArmController.chord_scale`);
4. no joint's velocity changes faster than Franka's joint acceleration limit: the step's
   joint velocities are blended with the last step's (:meth:`ArmController.limit_acceleration`;
   the Cartesian acceleration caps of step 1 keep this from binding except where the arm's
   configuration changes fast for a small tool motion, near a singularity), and the blend
   is slowed again by step 3 if its chord breaks a speed cap (the caps come first: that can
   leave a joint's acceleration over its limit on rare steps, which
   ``benchmarks/arm_joint_accelerations.py`` counts);
5. joint servos (an integrated-velocity position servo plus a velocity feed-forward per
   joint, with Franka's torque limits on the joint) execute those velocities for ``dt``. The
   servo's setpoint restarts from the measured joints every control step, so a contact that
   stops the arm never lets the setpoint run ahead by more than one step's motion.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import mink
import mujoco
import numpy as np

ARM_JOINTS = tuple(f"panda/robot:panda0_joint{i}" for i in range(1, 8))
"""The arm's joint names in the attached scene (base to wrist)."""
ARM_PREFIX = "panda/"
TOOL_SITE = "panda/tool"

FRANKA_MAX_JOINT_VELOCITY = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
"""Franka's published joint velocity limits (rad/s), joints 1-7."""
FRANKA_MAX_JOINT_ACCELERATION = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""Franka's published joint acceleration limits (rad/s^2), joints 1-7."""
FRANKA_MAX_JOINT_TORQUE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
"""Franka's published joint torque limits (N m), joints 1-7 (also the model's forcerange)."""
HOME_CONFIGURATION = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, -math.pi / 4)
"""The posture the IK is pulled towards (rad): elbow up, hand down."""

BLOCK_CENTRE_FROM_FLANGE = 0.2
"""Distance (m) from the flange (link7 frame) to the grasp block's centre along the hand axis."""
PEG_TIP_FROM_BLOCK = 0.15
"""Distance (m) from the block's centre to the peg tip (as on the v0 robot)."""
FINGER_CLOSED = 0.015
"""Finger opening (m) that holds the 30 mm grasp block."""
ON_LIMIT = ("scale", "abort")
MAX_LEAD = (0.005, 0.02)
"""Largest lead (m, rad) of the desired tool pose over the measured one."""
LIMIT_GAIN = 0.2
"""Share of the remaining distance to a joint limit (or to the minimum collision distance) the
IK may close per control step: the arm slows down over a few steps as it nears a limit,
instead of stopping at it in one step (mink's default is 0.95)."""
IK_DAMPING = 1e-6
"""Levenberg-Marquardt damping of the IK's QP: small, so that near a singularity the joint
velocity limits, not the damping, decide how far the arm follows (and the scaling stops it)."""
POSTURE_COST = 1e-5
"""Weight of the pull to the home posture in the IK: small, so it does not bend the tool's
motion (mink adds it to the QP's objective rather than projecting it into the null space)."""
TRACKING_GAIN = 5.0
"""Feedback gain (1/s) on the tracking error of the tool pose."""


def franka_assets_dir() -> Path:
    """Folder of Gymnasium-Robotics' Franka MJCF (``assets.xml``, ``chain.xml``, meshes)."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the v1 envs need gymnasium-robotics (pip install gymnasium-robotics)")
    root = Path(spec.submodule_search_locations[0])
    return root / "envs" / "assets" / "kitchen_franka" / "franka_assets"


def franka_spec() -> mujoco.MjSpec:
    """Gymnasium-Robotics' Franka Panda (arm, hand, fingers, position actuators) as an MjSpec."""
    folder = franka_assets_dir()
    xml = (
        f'<mujoco><include file="{folder}/assets.xml"/>'
        f'<include file="{folder}/actuator.xml"/>'
        f'<worldbody><include file="{folder}/chain.xml"/></worldbody></mujoco>'
    )
    spec = mujoco.MjSpec.from_string(xml)
    # assets.xml sets meshdir relative to its own folder; the include resolved the mesh paths
    # against the including folder instead, so point them at the meshes explicitly.
    spec.meshdir = ""
    for mesh in spec.meshes:
        mesh.file = str(folder / "meshes" / Path(mesh.file).relative_to(folder))
    return spec


_JOINT_VECTORS = (
    "max_joint_velocity",
    "max_joint_acceleration",
    "max_joint_torque",
    "servo_stiffness",
)


@dataclass(frozen=True)
class ArmLimits:
    """Joint-space limits of the arm and what the controller does when one binds.

    The Cartesian rate limits (tool speed and acceleration) stay in
    :class:`fabco_envs.RobotLimits`, as on v0; these are the arm's own.

    Attributes:
        max_joint_velocity: per-joint speed limits (7,), rad/s (Franka's published ones).
        max_joint_acceleration: per-joint acceleration limits (7,), rad/s^2 (Franka's
            published ones); the controller changes each joint's velocity by at most this
            times ``dt`` per control step, unless a Cartesian speed cap, which comes first,
            slows the step further.
        max_joint_torque: per-joint torque limits of the servos (7,), N m.
        joint_range: per-joint position limits ``((lo, hi), ...)`` (7 pairs, rad); None reads
            them from the model (Franka's published limits in Gymnasium-Robotics' MJCF).
        joint_margin: the IK keeps each joint this far (rad) inside its range.
        on_limit: ``"scale"`` (default): the command is reduced to what the arm can do, as
            UR's controller does; ``"abort"``: as libfranka does, a command outside a limit
            ends the episode with ``info["robot_fault"]`` naming it.
        collision_avoidance: the IK keeps the arm's links (not the peg) at least
            ``collision_distance`` (m) from the table and the obstacles (self-collision
            between the links is left to MuJoCo's contacts).
        collision_distance: the minimum distance the collision avoidance keeps (m).
        servo_stiffness: position gain of the joint servos (7,), N m/rad.
    """

    max_joint_velocity: tuple[float, ...] = FRANKA_MAX_JOINT_VELOCITY
    max_joint_acceleration: tuple[float, ...] = FRANKA_MAX_JOINT_ACCELERATION
    max_joint_torque: tuple[float, ...] = FRANKA_MAX_JOINT_TORQUE
    joint_range: tuple[tuple[float, float], ...] | None = None
    joint_margin: float = 0.01
    on_limit: str = "scale"
    collision_avoidance: bool = True
    collision_distance: float = 0.01
    servo_stiffness: tuple[float, ...] = (1e4, 1e4, 1e4, 1e4, 2500.0, 2500.0, 2500.0)

    def __post_init__(self) -> None:
        for name in _JOINT_VECTORS:
            values = tuple(float(v) for v in getattr(self, name))
            if len(values) != 7 or not all(math.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"ArmLimits.{name} must be 7 positive numbers, got {values!r}")
            object.__setattr__(self, name, values)
        if self.joint_range is not None:
            ranges = tuple((float(lo), float(hi)) for lo, hi in self.joint_range)
            if len(ranges) != 7 or not all(lo < hi for lo, hi in ranges):
                raise ValueError(
                    f"ArmLimits.joint_range must be 7 (low, high) pairs, got {self.joint_range!r}"
                )
            object.__setattr__(self, "joint_range", ranges)
        if self.on_limit not in ON_LIMIT:
            raise ValueError(f"ArmLimits.on_limit must be one of {ON_LIMIT}, got {self.on_limit!r}")
        for name in ("joint_margin", "collision_distance"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"ArmLimits.{name} must be >= 0, got {value!r}")

    def to_dict(self) -> dict:
        """JSON-serialisable form (for model configs and dataset sidecars)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> ArmLimits:
        """Inverse of :meth:`to_dict`."""
        values = dict(values)
        for name in _JOINT_VECTORS:
            if name in values:
                values[name] = tuple(values[name])
        if values.get("joint_range") is not None:
            values["joint_range"] = tuple(tuple(r) for r in values["joint_range"])
        return cls(**values)


def _euler_from_matrix(r: np.ndarray) -> tuple[float, float, float]:
    """Extrinsic xyz Euler angles (roll, pitch, yaw), rad, of ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    pitch = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])


def matrix_from_euler(euler: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of extrinsic xyz Euler angles ``[roll, pitch, yaw]`` (rad)."""
    quat = np.empty(4)
    mujoco.mju_euler2Quat(quat, np.asarray(euler, dtype=float), "XYZ")
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def tool_pose(data: mujoco.MjData, site_id: int) -> np.ndarray:
    """The tool site's pose ``[x, y, z, roll, pitch, yaw]`` (m, rad), float64 (6,)."""
    x, y, z = data.site_xpos[site_id].tolist()
    return np.array([x, y, z, *_euler_from_matrix(data.site_xmat[site_id].reshape(3, 3))])


def attach_arm(
    scene: mujoco.MjSpec,
    base_pos: tuple[float, float, float],
    base_yaw: float,
) -> None:
    """Attach the Franka, holding the peg, to a task scene (in place).

    Args:
        scene: the task scene without a robot (table, obstacles, cameras).
        base_pos: where the arm's base (link0) stands in the world (m).
        base_yaw: the base's rotation about the world z axis (rad); 0 has the arm reaching
            along +x.

    The arm's joints get Franka's torque limits (``actfrcrange``), a rotor inertia of
    0.1 kg m^2 and no passive damping (the kitchen model's damping of 100 N m s/rad stood in
    for a velocity controller; here the servos provide it). Each arm joint gets an
    ``intvelocity`` position servo (ctrl: joint velocity, rad/s) and a ``velocity`` servo
    (ctrl: the same joint velocity, as feed-forward damping); actuators ``0..6`` and ``7..13``.
    """
    arm = franka_spec()
    for actuator in list(arm.actuators):
        arm.delete(actuator)
    arm.nuser_actuator = -1  # the deleted actuators' user data; avoids an attach conflict
    for name in ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2"):
        arm.delete(arm.joint(name))
    for body, side in (("panda0_leftfinger", 1.0), ("panda0_rightfinger", -1.0)):
        finger = arm.body(body)
        # The fingers' slide axes are +-y in their frames, which are yawed by -45 degrees.
        finger.pos = finger.pos + side * FINGER_CLOSED * np.array(
            [math.sin(math.pi / 4), math.cos(math.pi / 4), 0.0]
        )
        for geom in finger.geoms:
            geom.contype = 0
            geom.conaffinity = 0
    hand = arm.body("panda0_link7")
    block = BLOCK_CENTRE_FROM_FLANGE
    tip = block + PEG_TIP_FROM_BLOCK
    # Peg and block hang below the flange along the hand's z axis; no collisions with the
    # fingers, which belong to child bodies (parent-child contacts are filtered).
    hand.add_geom(
        name="block",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.015, 0.015, 0.02],
        pos=[0, 0, block],
        rgba=[0.2, 0.4, 0.8, 1],
        mass=0.05,
    )
    hand.add_geom(
        name="peg",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.0015, 0.0015, 0.065],
        pos=[0, 0, tip - 0.065],
        rgba=[0.85, 0.85, 0.9, 1],
        mass=0.01,
    )
    # Tool frame: z up the peg (hand's -z), x along the world x axis at the nominal pose
    # (the hand is yawed by -45 degrees about its axis relative to link7).
    tool_quat = np.empty(4)
    mujoco.mju_euler2Quat(tool_quat, np.array([math.pi, 0.0, -math.pi / 4]), "XYZ")
    hand.add_site(name="tool", pos=[0, 0, tip], quat=tool_quat, size=[0.003] * 3, rgba=[1, 0, 0, 1])

    base_quat = np.empty(4)
    mujoco.mju_euler2Quat(base_quat, np.array([0.0, 0.0, base_yaw]), "XYZ")
    frame = scene.worldbody.add_frame(pos=list(base_pos), quat=base_quat)
    frame.attach_body(arm.body("panda0_link0"), ARM_PREFIX, "")
    # The peg scenes disable parent filtering for their floating peg; the arm needs it on so
    # that neighbouring links, which overlap at their joints, do not collide.
    scene.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    for i, name in enumerate(ARM_JOINTS):
        joint = scene.joint(name)
        joint.damping = [0.0, 0.0, 0.0]
        joint.armature = 0.1
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.actfrcrange = [-FRANKA_MAX_JOINT_TORQUE[i], FRANKA_MAX_JOINT_TORQUE[i]]
    for name in ARM_JOINTS:
        act = scene.add_actuator(name=name + "/position", target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_intvelocity(kp=1.0)
        act.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.actrange = scene.joint(name).range
    for name in ARM_JOINTS:
        act = scene.add_actuator(name=name + "/velocity", target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_velocity(kv=1.0)


class ArmController:
    """Twist -> joint velocities with mink's differential IK, within the arm's limits.

    Args:
        model: the compiled scene (arm attached by :func:`attach_arm`).
        limits: the arm's limits.
        obstacle_geoms: names of the scene geoms the arm's links keep away from.
        dt: control period (s).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        limits: ArmLimits,
        obstacle_geoms: tuple[str, ...],
        dt: float,
    ) -> None:
        self.model = model
        self.limits = limits
        self.dt = dt
        self.configuration = mink.Configuration(model)
        self.joint_names = ARM_JOINTS
        self.qpos_adr = np.array([model.joint(n).qposadr[0] for n in ARM_JOINTS])
        self.dof_adr = np.array([model.joint(n).dofadr[0] for n in ARM_JOINTS])
        self.joint_range = np.array(
            limits.joint_range
            if limits.joint_range is not None
            else [model.jnt_range[model.joint(n).id] for n in ARM_JOINTS]
        )
        self.max_velocity = np.array(limits.max_joint_velocity)
        self.max_acceleration = np.array(limits.max_joint_acceleration)
        self.previous_velocity = np.zeros(model.nv)
        self.tool_id = model.site(TOOL_SITE).id
        self._scratch = mujoco.MjData(model)
        self.tool_task = mink.FrameTask(
            TOOL_SITE, "site", position_cost=1.0, orientation_cost=1.0, gain=1.0
        )
        self.posture_task = mink.PostureTask(model, cost=POSTURE_COST)
        self.home = np.array(HOME_CONFIGURATION)
        posture = self.configuration.q.copy()
        posture[self.qpos_adr] = self.home
        self.posture_task.set_target(posture)
        if limits.joint_range is not None:
            # mink reads the ranges from the model; a narrower range replaces them there.
            for name, (lo, hi) in zip(ARM_JOINTS, self.joint_range, strict=True):
                model.jnt_range[model.joint(name).id] = (lo, hi)
        self.position_limit = mink.ConfigurationLimit(
            model, gain=LIMIT_GAIN, min_distance_from_limits=limits.joint_margin
        )
        self.velocity_limit = mink.VelocityLimit(
            model, dict(zip(ARM_JOINTS, self.max_velocity.tolist(), strict=True))
        )
        self.qp_limits: list[mink.Limit] = [self.position_limit, self.velocity_limit]
        if limits.collision_avoidance:
            links = [g for g in _arm_collision_geoms(model) if model.geom(g).name not in PEG_GEOMS]
            pairs: list[tuple[list, list]] = [(links, list(obstacle_geoms))]
            self.collision_limit = mink.CollisionAvoidanceLimit(
                model,
                pairs,
                gain=LIMIT_GAIN,
                minimum_distance_from_collisions=limits.collision_distance,
                collision_detection_distance=limits.collision_distance + 0.03,
            )
            self.qp_limits.append(self.collision_limit)

    def set_posture(self, q: np.ndarray) -> None:
        """Use joint configuration ``q`` (7,) as the posture the IK is pulled towards."""
        posture = self.configuration.q.copy()
        posture[self.qpos_adr] = q
        self.posture_task.set_target(posture)

    def reset(self, data: mujoco.MjData) -> None:
        """Start tracking from the tool's pose in ``data`` (after a reset or a placement), the
        joints moving as ``data.qvel`` says (the acceleration limit starts from there)."""
        self.previous_velocity = data.qvel.copy()
        self.desired_position = data.site_xpos[self.tool_id].copy()
        self.desired_rotation = data.site_xmat[self.tool_id].reshape(3, 3).copy()

    def tracking_feedback(self) -> np.ndarray:
        """Feedback twist (6,) on the tool's tracking error, to add to the command.

        The desired tool pose (advanced by :meth:`advance`) may lead the measured pose (set
        by :meth:`update`) by at most :data:`MAX_LEAD`, so that a contact or a limit that
        holds the tool back cannot wind it up; the feedback is ``TRACKING_GAIN`` times that
        lead (m/s, rad/s).
        """
        data = self.configuration.data
        position = data.site_xpos[self.tool_id].copy()
        rotation = data.site_xmat[self.tool_id].reshape(3, 3).copy()
        position_error = _clip(self.desired_position - position, MAX_LEAD[0])
        rotation_error = _clip(_rotation_vector(self.desired_rotation @ rotation.T), MAX_LEAD[1])
        self.desired_position = position + position_error
        self.desired_rotation = _rotation_matrix(rotation_error) @ rotation
        return TRACKING_GAIN * np.concatenate([position_error, rotation_error])

    def advance(self, twist: np.ndarray) -> None:
        """Advance the desired tool pose by ``twist`` (6,) over one ``dt``."""
        self.desired_position = self.desired_position + twist[:3] * self.dt
        self.desired_rotation = _rotation_matrix(twist[3:] * self.dt) @ self.desired_rotation

    def scaled_velocities(
        self, twist: np.ndarray, speed_caps: tuple[float, float], iterations: int = 4
    ) -> tuple[np.ndarray, float]:
        """Joint velocities (nv,) for ``s * twist`` with the largest scale ``s`` in [0, 1]
        the arm can follow without leaving its direction, and ``s``.

        The QP with the limits gives the closest motion it can; when a limit binds (or the
        arm nears a singularity, where the damping holds it back), that motion's tool twist
        strays from the command, and the command is scaled down by the share of it the arm
        did follow (up to ``iterations`` QPs), so the tool slows down along the commanded
        direction instead of drifting sideways. When no scale converges, the tool holds
        still (``s = 0``).
        """
        weights = np.repeat(1.0 / np.asarray(speed_caps), 3)
        command = twist * weights
        reference = float(np.linalg.norm(command))
        scale = 1.0
        velocity = self.joint_velocities(twist)
        for iteration in range(iterations):
            achieved = self.tool_twist(velocity) * weights
            error = float(np.linalg.norm(achieved - scale * command))
            if error <= 0.02 * scale * reference + 1e-3:
                return velocity, scale
            scale = min(scale, self.command_share(velocity, twist, speed_caps))
            if iteration == 0:
                # The joint limits scale exactly: the unconstrained motion, slowed until no
                # joint moves faster than its speed limit or than the position limit lets
                # it approach its range's end (the rate mink's ConfigurationLimit allows).
                free = self.joint_velocities(twist, with_limits=False)[self.dof_adr]
                ratio = self.joint_speed_caps(free) / np.maximum(np.abs(free), 1e-12)
                scale = min(scale, float(ratio.min()))
            velocity = self.joint_velocities(scale * twist)
        return self.joint_velocities(np.zeros(6)), 0.0

    def joint_speed_caps(self, rates: np.ndarray) -> np.ndarray:
        """:func:`joint_speed_caps` (7,) of arm joint velocities ``rates`` (7,) at the
        configuration set by :meth:`update`."""
        q = self.configuration.q[self.qpos_adr]
        return joint_speed_caps(
            q, rates, self.joint_range, self.max_velocity, self.limits.joint_margin, self.dt
        )

    def command_share(
        self, velocity: np.ndarray, twist: np.ndarray, speed_caps: tuple[float, float]
    ) -> float:
        """The share (>= 0) of the commanded ``twist`` (6,) that joint velocities (nv,) make
        along its direction: the projection of the tool twist they produce on the command,
        linear and angular parts weighted by their speed caps (m/s, rad/s)."""
        weights = np.repeat(1.0 / np.asarray(speed_caps), 3)
        command = twist * weights
        achieved = self.tool_twist(velocity) * weights
        return max(0.0, float(np.dot(achieved, command)) / max(float(command @ command), 1e-18))

    def chord_scale(
        self, velocity: np.ndarray, speed_caps: tuple[float, float], iterations: int = 3
    ) -> float:
        """The factor (in (0, 1]) that slows joint velocities (nv,) until the tool's actual
        motion over one ``dt`` keeps the Cartesian speed caps (m/s, rad/s).

        The IK is first order: ``J q_dot`` meets the command, but over a 50 ms step with wrist
        joints near 2 rad/s the tool's chord (the forward kinematics at ``q + q_dot dt``)
        is longer than ``J q_dot dt`` by the arm's curvature: in combined translation and
        rotation it can exceed the linear cap even while the servos follow their setpoints
        closely (``docs/arm.md``). Slowing every joint by the same factor keeps the
        joint-space direction; the second-order part shrinks faster than the first, so the
        factor found by dividing by the chord's excess is on the safe side.
        """
        data = self._scratch
        start = self.configuration.data
        position = start.site_xpos[self.tool_id].copy()
        rotation = start.site_xmat[self.tool_id].reshape(3, 3).copy()
        factor = 1.0
        for _ in range(iterations):
            data.qpos[:] = self.configuration.q
            mujoco.mj_integratePos(self.model, data.qpos, factor * velocity, self.dt)
            mujoco.mj_kinematics(self.model, data)
            linear = np.linalg.norm(data.site_xpos[self.tool_id] - position) / self.dt
            turned = data.site_xmat[self.tool_id].reshape(3, 3) @ rotation.T
            angular = np.linalg.norm(_rotation_vector(turned)) / self.dt
            excess = max(linear / speed_caps[0], angular / speed_caps[1])
            if excess <= 1.0:
                break
            factor /= excess
        return factor

    def limit_acceleration(self, velocity: np.ndarray) -> tuple[np.ndarray, float]:
        """Joint velocities (nv,) no joint reaches faster than its acceleration limit from the
        last step's, and the share ``alpha`` in [0, 1] of the change that was kept.

        ``v = v_prev + alpha (velocity - v_prev)`` with the largest ``alpha`` for which no
        joint's velocity changes by more than ``max_joint_acceleration * dt``: one factor for
        all joints, so the tool's twist ``J v`` is a blend of the last step's and this one's
        rather than a new direction (per-joint clipping would send the tool anywhere). The
        position limits come first: a joint still slows down as it nears its range's end
        (at the rate mink's ``ConfigurationLimit`` allows), at any deceleration. ``v_prev``
        is :attr:`previous_velocity`, which the env sets to what it executes.
        """
        previous = self.previous_velocity
        change = (velocity - previous)[self.dof_adr]
        allowed = self.max_acceleration * self.dt
        alpha = float(min(1.0, (allowed / np.maximum(np.abs(change), 1e-12)).min()))
        out = velocity.copy()
        if alpha < 1.0:
            joint = previous[self.dof_adr] + alpha * change
            cap = self.joint_speed_caps(joint)
            out[self.dof_adr] = np.clip(joint, -cap, cap)
        return out, alpha

    def tool_twist(self, velocity: np.ndarray) -> np.ndarray:
        """The tool twist (6,) (world frame) that joint velocities (nv,) produce now."""
        jac = np.empty((6, self.model.nv))
        mujoco.mj_jacSite(self.model, self.configuration.data, jac[:3], jac[3:], self.tool_id)
        return jac @ velocity

    def update(self, qpos: np.ndarray) -> None:
        """Set the IK's configuration to the measured joints ``qpos`` (nq,)."""
        self.configuration.update(qpos)

    def joint_velocities(self, twist: np.ndarray, with_limits: bool = True) -> np.ndarray:
        """Joint velocities (nv,) that move the tool by ``twist`` (6,) over one ``dt``.

        From the configuration set by :meth:`update`. With ``with_limits`` the QP holds the
        joint position and velocity limits (and collision avoidance); without, it is damped
        least squares on the same tasks.
        """
        data = self.configuration.data
        position = data.site_xpos[self.tool_id]
        rotation = mink.SO3.from_matrix(data.site_xmat[self.tool_id].reshape(3, 3))
        target = mink.SE3.from_rotation_and_translation(
            mink.SO3.exp(twist[3:] * self.dt) @ rotation, position + twist[:3] * self.dt
        )
        self.tool_task.set_target(target)
        return mink.solve_ik(
            self.configuration,
            [self.tool_task, self.posture_task],
            self.dt,
            solver="daqp",
            damping=IK_DAMPING,
            limits=self.qp_limits if with_limits else [],
        )

    def violated_limit(
        self, qpos: np.ndarray, velocity: np.ndarray, previous: np.ndarray
    ) -> str | None:
        """The first joint limit a joint velocity (nv,) breaks over one ``dt``, after the
        last step's ``previous`` (nv,), or None.

        Names are ``"joint_velocity:<joint>"``, ``"joint_acceleration:<joint>"``,
        ``"joint_position:<joint>"`` and ``"collision"``.
        """
        v = velocity[self.dof_adr]
        over = np.flatnonzero(np.abs(v) > self.max_velocity)
        if over.size:
            return f"joint_velocity:{_short(self.joint_names[over[0]])}"
        change = np.abs(v - previous[self.dof_adr])
        jump = np.flatnonzero(change > self.max_acceleration * self.dt)
        if jump.size:
            return f"joint_acceleration:{_short(self.joint_names[jump[0]])}"
        q_next = qpos[self.qpos_adr] + v * self.dt
        margin = self.limits.joint_margin
        outside = np.flatnonzero(
            (q_next < self.joint_range[:, 0] + margin) | (q_next > self.joint_range[:, 1] - margin)
        )
        if outside.size:
            return f"joint_position:{_short(self.joint_names[outside[0]])}"
        if self.limits.collision_avoidance:
            constraint = self.collision_limit.compute_qp_inequalities(self.configuration, self.dt)
            if constraint.G is not None and np.any(constraint.G @ velocity > constraint.h + 1e-6):
                return "collision"
        return None

    def solve_pose(
        self, data: mujoco.MjData, pose: np.ndarray, start: np.ndarray, iterations: int = 200
    ) -> tuple[np.ndarray, float]:
        """Joint configuration (7,) that puts the tool at ``pose`` (6,), from ``start`` (7,).

        Returns the configuration and the remaining position error (m). Uses the QP with the
        joint limits, stepping at most 10 mm per iteration.
        """
        target = mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(matrix_from_euler(pose[3:])), np.asarray(pose[:3], dtype=float)
        )
        q = data.qpos.copy()
        q[self.qpos_adr] = start
        self.configuration.update(q)
        self.tool_task.set_target(target)
        error = math.inf
        for _ in range(iterations):
            velocity = mink.solve_ik(
                self.configuration,
                [self.tool_task, self.posture_task],
                1.0,
                solver="daqp",
                damping=1e-3,
                limits=[self.position_limit],
            )
            self.configuration.integrate_inplace(np.clip(velocity, -0.05, 0.05), 1.0)
            now = self.configuration.get_transform_frame_to_world(TOOL_SITE, "site")
            error = float(np.linalg.norm(now.translation() - target.translation()))
            rotation = float(np.linalg.norm((now.rotation().inverse() @ target.rotation()).log()))
            if error < 1e-5 and rotation < 1e-4:
                break
        return self.configuration.q[self.qpos_adr].copy(), error

    def diagnostics(self, data: mujoco.MjData) -> tuple[float, str, float]:
        """(smallest joint-limit margin (rad), its joint, smallest singular value of the
        tool Jacobian (6, 7); m/rad)."""
        q = data.qpos[self.qpos_adr]
        margins = np.minimum(q - self.joint_range[:, 0], self.joint_range[:, 1] - q)
        worst = int(np.argmin(margins))
        jac = np.empty((6, self.model.nv))
        mujoco.mj_jacSite(self.model, data, jac[:3], jac[3:], self.tool_id)
        sigma = np.linalg.svd(jac[:, self.dof_adr], compute_uv=False)[-1]
        return float(margins[worst]), _short(self.joint_names[worst]), float(sigma)


PEG_GEOMS = (ARM_PREFIX + "block", ARM_PREFIX + "peg")


def joint_speed_caps(
    q: np.ndarray,
    rates: np.ndarray,
    joint_range: np.ndarray,
    max_velocity: np.ndarray,
    margin: float,
    dt: float,
) -> np.ndarray:
    """Per-joint speed caps (..., 7) (rad/s) at ``q`` (..., 7) for motion ``rates`` (..., 7):
    the joint's speed limit, or towards a range end ``LIMIT_GAIN * room / dt`` if lower (the
    rate mink's ``ConfigurationLimit`` allows the controller, with ``room`` the distance to
    the range less ``margin``)."""
    low, high = joint_range[:, 0] + margin, joint_range[:, 1] - margin
    room = np.maximum(np.where(rates > 0, high - q, q - low), 0.0)
    return np.minimum(max_velocity, LIMIT_GAIN * room / dt)


def _rotation_vector(matrix: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a rotation matrix (3, 3) (MuJoCo's quaternion functions, which
    cost a fraction of mink's Lie-group objects in this per-step loop)."""
    quat, vector = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(matrix).ravel())
    mujoco.mju_quat2Vel(vector, quat, 1.0)
    return vector


def _rotation_matrix(vector: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a rotation vector (3,)."""
    angle = float(np.linalg.norm(vector))
    if angle < 1e-12:
        return np.eye(3)
    quat, matrix = np.empty(4), np.empty(9)
    mujoco.mju_axisAngle2Quat(quat, vector / angle, angle)
    mujoco.mju_quat2Mat(matrix, quat)
    return matrix.reshape(3, 3)


def _clip(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


def _short(joint: str) -> str:
    """``panda/robot:panda0_joint4`` -> ``joint4``."""
    return joint.rsplit("_", 1)[-1]


def _arm_collision_geoms(model: mujoco.MjModel) -> list[int]:
    """Ids of the arm's colliding geoms (links and hand), excluding the peg."""
    ids = []
    for gid in range(model.ngeom):
        body = model.body(model.geom_bodyid[gid]).name
        if body.startswith(ARM_PREFIX) and (model.geom_contype[gid] or model.geom_conaffinity[gid]):
            ids.append(gid)
    return ids
