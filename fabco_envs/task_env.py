"""The MuJoCo scene and robot shared by both FABCO tasks (a Gymnasium ``MujocoEnv``).

A task env runs in one of two modes:

- ``mode="robot"`` (default): the action is a target twist (m/s, rad/s) executed by the
  simulated robot with its speed, acceleration and reach limits (:mod:`fabco_envs.robot`);
- ``mode="demonstration"``: the action is the pose of the hand-held interface at the next
  step (m, rad); the peg is placed there kinematically, with no robot limits, and the same
  observation and task checks are applied. This is how demonstrations are performed.

Subclasses describe a task: its scene file, workspace, initial pose, target and the rules
that decide success and failure (``_update_task``).
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import error, spaces
from gymnasium.envs.mujoco import MujocoEnv

from fabco_envs.robot import (
    RobotLimits,
    angular_velocity_to_euler_rates,
    as_robot_limits,
    limit_twist,
    wrap_angle,
)
from fabco_envs.workspace import outside_workspace

ASSETS = Path(__file__).parent / "assets"
OBS_TYPES = ("pose", "environment_state_agent_pos", "pixels_agent_pos")
MODES = ("robot", "demonstration")
ACTION_BOUND_FACTOR = 4.0
"""The twist action space is this many times the robot's speed limits; the robot saturates."""
OBSERVATION_MARGIN = 0.5
"""Positions in the observation space reach this far (m) beyond the workspace."""
CHECKS_PER_STEP = 5
"""Workspace and contact checks per control step (every 10 ms at the default rates)."""


# Joint order in the scene: x, y, z, yaw, pitch, roll (see assets/robot.xml).
_POSE_FROM_QPOS = np.array([0, 1, 2, 5, 4, 3])


class FabcoTaskEnv(MujocoEnv, ABC):
    """Base class of the FABCO task envs; see :class:`PegInsertionEnv` for the full contract."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    scene_file: str
    workspace_low: np.ndarray
    workspace_high: np.ndarray
    initial_pose: np.ndarray
    target: np.ndarray

    def __init__(
        self,
        render_mode: str | None = None,
        obs_type: str = "pose",
        mode: str = "robot",
        robot_limits: RobotLimits | dict | None = None,
        reset_noise_scale: float = 0.002,
        width: int = 320,
        height: int = 240,
        camera_name: str = "front",
    ) -> None:
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        if render_mode == "human" and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            raise RuntimeError(
                "render_mode='human' needs a display, and none is set (DISPLAY is empty). "
                "To render headless, set MUJOCO_GL=egl and use render_mode='rgb_array'."
            )
        for name, size in (("width", width), ("height", height)):
            if not isinstance(size, int | np.integer) or isinstance(size, bool) or size <= 0:
                raise ValueError(f"{name} must be a positive number of pixels, got {size!r}")
        self.obs_type = obs_type
        self.mode = mode
        self.robot_limits = as_robot_limits(robot_limits)
        self.reach = self.robot_limits.reach(self.workspace_low, self.workspace_high)
        self.reset_noise_scale = self._checked_noise_scale(reset_noise_scale)
        self._workspace_bounds = (self.workspace_low.tolist(), self.workspace_high.tolist())
        self._pose = np.array(self.initial_pose, dtype=float)
        self._image_size = (height, width)

        super().__init__(
            str(ASSETS / self.scene_file),
            frame_skip=25,
            observation_space=None,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
        )
        if render_mode == "rgb_array" or obs_type == "pixels_agent_pos":
            self._check_framebuffer(width, height)
        self._configure_robot()
        self._contact_sensors = np.array(
            [self.model.sensor(f"contact:{name}").adr[0] for name in self.obstacle_geom_names()],
            dtype=int,
        )
        self._pixels_renderer: mujoco.Renderer | None = None
        self.observation_space = self._make_observation_space()
        self.action_space = self._make_action_space()
        self._action_bounds = (
            self.action_space.low.astype(np.float64),
            self.action_space.high.astype(np.float64),
        )
        self._dt = float(self.dt)  # MujocoEnv's dt reads the model's options each time
        self._needs_reset = True
        self._command = np.zeros(6)

    # ----------------------------------------------------------------- set-up
    def _scene_spec(self) -> mujoco.MjSpec:
        """The task scene with its robot (here the scene file as it is)."""
        return mujoco.MjSpec.from_file(str(ASSETS / self.scene_file))

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Compile :meth:`_scene_spec` with one contact sensor per obstacle geom.

        The sensors count the obstacle's contacts inside ``mj_step`` (MuJoCo's C code), so the
        per-substep obstacle check reads one number instead of scanning the contact list.
        """
        spec = self._scene_spec()
        for name in self.obstacle_geom_names():
            sensor = spec.add_sensor(
                name=f"contact:{name}",
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_GEOM,
                objname=name,
            )
            sensor.intprm[:3] = [1, 0, 1]  # data="found", no reduction, one contact
        model = spec.compile()
        model.vis.global_.offwidth = self.width
        model.vis.global_.offheight = self.height
        return model, mujoco.MjData(model)

    @classmethod
    def robot_volume(cls, limits: RobotLimits) -> np.ndarray:
        """The box (2, 3) ``[low, high]`` (m) the tool's positions can lie in with ``limits``:
        robot data and models of this task stay inside it. Here the robot's reachable box
        (its joint ranges); an arm overrides it."""
        return limits.reach(cls.workspace_low, cls.workspace_high)

    def _checked_noise_scale(self, scale: object) -> float:
        """A finite noise scale >= 0 that keeps every noisy initial pose inside the reach box."""
        if (
            not isinstance(scale, int | float | np.integer | np.floating)
            or isinstance(scale, bool)
            or not math.isfinite(scale)
            or scale < 0
        ):
            raise ValueError(f"reset_noise_scale must be a finite number >= 0, got {scale!r}")
        low, high = self.reach
        start = np.asarray(self.initial_pose, dtype=float)
        room = np.minimum(start[:3] - low, high - start[:3])
        if scale > room.min():
            axis = "xyz"[int(np.argmin(room))]
            raise ValueError(
                f"reset_noise_scale={scale!r} (m, rad) would put the initial pose outside the "
                f"robot's reachable box along {axis}: at most {room.min():.3f} here"
            )
        return float(scale)

    def _configure_robot(self) -> None:
        """Write the robot's limits into the compiled model."""
        limits, model = self.robot_limits, self.model
        for axis, name in enumerate("xyz"):
            model.jnt_range[model.joint(name).id] = self.reach[:, axis]
        for name in ("vx", "vy", "vz"):
            model.actuator_forcerange[model.actuator(name).id] = (
                -limits.max_force,
                limits.max_force,
            )
        for name in ("yaw_rate", "pitch_rate", "roll_rate"):
            model.actuator_forcerange[model.actuator(name).id] = (
                -limits.max_torque,
                limits.max_torque,
            )
        model.actuator_dynprm[:, 0] = limits.lag

    def obstacle_geom_names(self) -> tuple[str, ...]:
        """Geoms the peg must not touch (none by default)."""
        return ()

    def _make_observation_space(self) -> spaces.Space:
        low = np.concatenate([self.workspace_low - OBSERVATION_MARGIN, [-np.pi] * 3])
        high = np.concatenate([self.workspace_high + OBSERVATION_MARGIN, [np.pi] * 3])
        pose = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        if self.obs_type == "pose":
            return pose
        target = spaces.Box(
            (self.workspace_low - OBSERVATION_MARGIN).astype(np.float32),
            (self.workspace_high + OBSERVATION_MARGIN).astype(np.float32),
            dtype=np.float32,
        )
        parts: dict[str, spaces.Space] = {"agent_pos": pose, "environment_state": target}
        if self.obs_type == "pixels_agent_pos":
            h, w = self._image_size
            parts["pixels"] = spaces.Dict(
                {self.camera_name: spaces.Box(0, 255, (h, w, 3), dtype=np.uint8)}
            )
        return spaces.Dict(parts)

    def _make_action_space(self) -> spaces.Box:
        if self.mode == "demonstration":
            space = self.observation_space
            return space if isinstance(space, spaces.Box) else space["agent_pos"]
        lim = self.robot_limits
        bound = ACTION_BOUND_FACTOR * np.array(
            [lim.max_linear_speed] * 3 + [lim.max_angular_speed] * 3, dtype=np.float32
        )
        return spaces.Box(-bound, bound, dtype=np.float32)

    # ----------------------------------------------------------------- state
    @property
    def pose(self) -> np.ndarray:
        """The TCP (peg tip) pose ``[x, y, z, roll, pitch, yaw]`` (m, rad), float64 (6,)."""
        return self._pose.copy()

    def _read_pose(self) -> None:
        x, y, z, yaw, pitch, roll = self.data.qpos.tolist()
        self._pose = np.array([x, y, z, wrap_angle(roll), pitch, wrap_angle(yaw)])

    def _set_pose(self, pose: np.ndarray, velocity: np.ndarray | None = None) -> None:
        qpos = np.empty(6)
        qpos[_POSE_FROM_QPOS] = pose
        qvel = np.zeros(6)
        if velocity is not None:
            qvel[_POSE_FROM_QPOS] = velocity
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        self._read_pose()

    def _observation(self) -> np.ndarray | dict[str, Any]:
        pose = self._pose.astype(np.float32)
        if self.obs_type == "pose":
            return pose
        obs: dict[str, Any] = {
            "agent_pos": pose,
            "environment_state": self.target.astype(np.float32),
        }
        if self.obs_type == "pixels_agent_pos":
            if self._pixels_renderer is None:
                h, w = self._image_size
                self._pixels_renderer = mujoco.Renderer(self.model, h, w)
            self._pixels_renderer.update_scene(self.data, camera=self.camera_name)
            obs["pixels"] = {self.camera_name: self._pixels_renderer.render().copy()}
        return obs

    def outside_workspace(self, position: Sequence[float]) -> bool:
        """Whether a TCP position (3,) in m lies outside the task workspace
        (:func:`fabco_envs.workspace.outside_workspace`: its sides and top; the floor is the
        table top, so a tip pressed onto the table is not outside)."""
        return outside_workspace(position, *self._workspace_bounds)

    def _touching_obstacle(self) -> bool:
        if self._contact_sensors.size == 0 or self.data.ncon == 0:
            return False
        return bool(self.data.sensordata[self._contact_sensors].any())

    # ----------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the scene; ``options`` may hold ``initial_pose`` (6,) and task options."""
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(
                f"options must be a dict (e.g. {{'initial_pose': [...]}}), "
                f"got {type(options).__name__} {options!r}"
            )
        options = dict(options or {})
        unknown = set(options) - self.reset_option_names()
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; "
                f"known: {sorted(self.reset_option_names())}"
            )
        pose = self._initial_pose_from(options.get("initial_pose"))
        gym.Env.reset(self, seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        if options.get("initial_pose") is None and self.reset_noise_scale > 0:
            pose = pose + self.np_random.uniform(-1, 1, 6) * self.reset_noise_scale
        self._set_pose(pose)
        mujoco.mj_forward(self.model, self.data)
        self._command = np.zeros(6)
        self._violated = self.outside_workspace(pose[:3])
        self._contact = self._touching_obstacle()
        self._reset_task(options)
        self._needs_reset = False
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info(success=False)

    def reset_option_names(self) -> set[str]:
        """Names ``reset(options=...)`` accepts."""
        return {"initial_pose"}

    def _initial_pose_from(self, value: Any) -> np.ndarray:
        if value is None:
            return np.array(self.initial_pose, dtype=float)
        pose = np.asarray(value, dtype=float)
        if pose.shape != (6,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"options['initial_pose'] must be 6 finite numbers, got {value!r}")
        if self.mode == "demonstration":
            # The hand-held interface may start anywhere the observation volume covers.
            self._checked_action(pose)
        else:
            self._check_start_reachable(pose)
        return pose

    def _check_start_reachable(self, pose: np.ndarray) -> None:
        """Raise ``ValueError`` naming the axes where a robot-mode start pose (6,) lies
        outside the robot's reachable box."""
        low, high = self.reach
        outside = [
            f"{name}={pose[i]:.3f} not in [{low[i]:.3f}, {high[i]:.3f}]"
            for i, name in enumerate("xyz")
            if not low[i] <= pose[i] <= high[i]
        ]
        if outside:
            raise ValueError(
                "options['initial_pose'] is outside the robot's reachable box: "
                + ", ".join(outside)
            )

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Advance one control step (dt = 0.05 s); see the task class for the rules."""
        if self._needs_reset:
            raise error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        action = self._checked_action(action)
        if self.mode == "robot":
            self._robot_step(action)
        else:
            self._demonstration_step(action)
        success, terminated = self._update_task()
        if self.render_mode == "human":
            self.render()
        reward = 1.0 if success else 0.0
        return self._observation(), reward, terminated, False, self._info(success)

    def _checked_action(self, action: np.ndarray) -> np.ndarray:
        if np.iscomplexobj(action):
            raise ValueError(f"action must be real numbers, got complex values {action!r}")
        array = np.asarray(action, dtype=np.float64)
        if array.shape != (6,):
            raise ValueError(f"action must have shape (6,), got {array.shape}")
        if not math.isfinite(array.sum()):
            bad = np.flatnonzero(~np.isfinite(array))
            names = self._action_names()
            entries = ", ".join(f"{names[i]}={array[i]}" for i in bad)
            raise ValueError(f"action has non-finite entries: {entries}")
        if self.mode == "demonstration":
            space = self.action_space
            outside = np.flatnonzero((array < space.low) | (array > space.high))
            if outside.size:
                names = self._action_names()
                entries = ", ".join(f"{names[i]}={array[i]:.3f}" for i in outside)
                raise ValueError(f"interface pose is outside the observation volume: {entries}")
            return array
        low, high = self._action_bounds
        return np.minimum(np.maximum(array, low), high)  # np.clip's values, at less overhead

    def _action_names(self) -> list[str]:
        if self.mode == "demonstration":
            return ["x", "y", "z", "roll", "pitch", "yaw"]
        return ["vx", "vy", "vz", "wx", "wy", "wz"]

    def _robot_step(self, twist: np.ndarray) -> None:
        self._command = limit_twist(twist, self._command, self.robot_limits, self._dt)
        rates = angular_velocity_to_euler_rates(self._pose[3:], self._command[3:])
        model, data = self.model, self.data
        data.ctrl[:] = (*self._command[:3].tolist(), *rates[::-1].tolist())  # yaw, pitch, roll
        substeps = self.frame_skip // CHECKS_PER_STEP
        qpos = data.qpos
        for _ in range(CHECKS_PER_STEP):
            mujoco.mj_step(model, data, nstep=substeps)
            self._violated = self._violated or self.outside_workspace(qpos[:3].tolist())
            self._contact = self._contact or self._touching_obstacle()
        self._read_pose()

    def _demonstration_step(self, pose: np.ndarray) -> None:
        delta = pose - self._pose
        delta[3:] = wrap_angle(delta[3:])
        self._set_pose(pose, velocity=delta / self._dt)
        self.data.time += self._dt
        mujoco.mj_forward(self.model, self.data)
        self._violated |= self.outside_workspace(pose[:3])
        self._contact |= self._touching_obstacle()

    # ----------------------------------------------------------------- task hooks
    def _reset_task(self, options: dict[str, Any]) -> None:
        """Reset task progress; ``options`` are the validated reset options."""

    @abstractmethod
    def _update_task(self) -> tuple[bool, bool]:
        """Update task progress after a step; return ``(success, terminated)``."""

    def _task_info(self) -> dict[str, Any]:
        return {}

    def _info(self, success: bool) -> dict[str, Any]:
        return {
            "is_success": bool(success),
            "workspace_violation": bool(self._violated),
            **self._task_info(),
        }

    # ----------------------------------------------------------------- rendering
    def _check_framebuffer(self, width: int, height: int) -> None:
        """Refuse an image size the GL driver's offscreen framebuffer cannot hold now, not at
        the first render: MuJoCo makes that buffer (``offwidth`` x ``offheight``, set to the
        image size) with each rendering context, so one context made here tells."""
        try:
            mujoco.Renderer(self.model, height, width).close()
        except mujoco.FatalError as err:
            super().close()
            raise ValueError(
                f"width={width}, height={height}: the GL driver's offscreen framebuffer cannot "
                f"hold an image this large ({err})"
            ) from None

    def render(self) -> np.ndarray | None:
        """Render with the ``render_mode`` given at construction."""
        try:
            return super().render()
        except Exception as exc:
            if os.environ.get("MUJOCO_GL") in ("egl", "osmesa"):
                raise
            raise RuntimeError(
                f"MuJoCo rendering failed ({exc}). Without a display, set MUJOCO_GL=egl "
                "before importing mujoco and use render_mode='rgb_array'."
            ) from exc

    def close(self) -> None:
        """Release rendering contexts."""
        if self._pixels_renderer is not None:
            self._pixels_renderer.close()
            self._pixels_renderer = None
        super().close()
