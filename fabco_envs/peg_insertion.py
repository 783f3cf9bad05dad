"""Peg insertion (``fabco/PegInsertion-v0``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from fabco_envs.task_env import FabcoTaskEnv
from fabco_envs.tasks import TaskSpec, register_task
from fabco_envs.tracking import ReferenceTrajectory

VIAL_INNER_HALF_WIDTH = 0.006
PEG_HALF_WIDTH = 0.0015
VIAL_HEIGHT = 0.06
INSERTION_DEPTH = 0.03
"""The tip counts as inserted this far (m) below the goal vial's rim."""
RIGHT_VIAL = np.array([0.15, 0.0])
LEFT_VIAL = np.array([-0.15, 0.0])
OBSTACLE_HEIGHT = 0.15

START_REGION = ((0.08, -0.10, 0.07), (0.22, 0.10, 0.14))
"""Where a person may start a demonstration (m): right of the wall, above the vials' rims
(60 mm) and below the wall's top (150 mm)."""
SCRIPTED_SPEED = (0.10, 0.16)
"""Range of a scripted demonstration's mean speed (m/s); its PCHIP peaks at ~1.45x that,
0.23 m/s at most (a mean of 0.18 m/s would peak at 0.26 m/s, past the 0.25 m/s limit)."""
SCRIPTED_CLEARANCE = (0.17, 0.21)
"""Range of a scripted demonstration's tip height over the obstacle wall (m)."""
SCRIPTED_START_NOISE = 0.002
"""Half-width of the uniform start shift in x and y of a scripted demonstration (m)."""


class PegInsertionEnv(FabcoTaskEnv):
    """Move a peg from the right vial, over an obstacle wall, into the left vial.

    The peg is 130 mm long with a 3 x 3 mm section and a 30 x 30 x 40 mm grasp block on top;
    the robot holds it by the block and its TCP is the peg tip. World frame: table top at
    z = 0, the right vial at x = +0.15 m, the left (goal) vial at x = -0.15 m, both 60 mm high
    with a 12 x 12 mm bore; the obstacle is a wall 20 mm thick and 150 mm high along y at x = 0,
    400 mm long, so it cannot be passed around inside the workspace. The workspace is
    500 x 300 x 230 mm: x in [-0.25, 0.25], y in [-0.15, 0.15], z in [0, 0.23] (m). Clearing
    the wall inside the workspace means passing with the tip between 0.15 and 0.23 m high.

    **Action** (``mode="robot"``): target twist ``Box(6,)`` float32
    ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s, angular velocity in the world frame), bounds 4x
    the robot's speed limits; finite out-of-bound actions are clipped to the bounds, then the
    robot saturates at its limits (:class:`fabco_envs.RobotLimits`). In
    ``mode="demonstration"`` the action is the next interface pose (same layout as the
    observation), applied kinematically with no robot limits.

    **Observation**: ``obs_type="pose"`` (default): the tip pose
    ``[x, y, z, roll, pitch, yaw]`` as ``Box(6,)`` float32 (m; rad, extrinsic xyz Euler,
    wrapped to (-pi, pi]); positions bounded 0.5 m beyond the workspace.
    ``"environment_state_agent_pos"``: ``{"agent_pos": pose, "environment_state": target}``
    with the goal vial's mouth ``(-0.15, 0, 0.06)`` as target (m);
    ``"pixels_agent_pos"`` adds ``"pixels": {"front": (H, W, 3) uint8}``.

    **Reward**: sparse, 1.0 on the step the task succeeds, else 0.0.

    **Success**: the tip is inserted in the left vial (within its bore and at least 30 mm
    below the rim) without having touched the obstacle and without having left the workspace.

    **Termination**: in robot mode on success, on obstacle contact or on leaving the
    workspace (neither can be undone). In demonstration mode never: the demonstrator ends
    the demonstration (a person pushes on to the bottom and lets go); ``is_success`` is true
    on every step from the insertion on, and the violations are recorded in ``info``.
    Truncation: ``max_episode_steps`` (300 = 15 s).

    **Info**: ``is_success``, ``workspace_violation`` and ``obstacle_contact`` (each sticky
    over the episode), ``inserted``.

    **Options**: ``robot_limits``, ``mode``, ``obs_type``, ``render_mode`` (``"rgb_array"``;
    ``"human"`` needs a display), ``reset_noise_scale`` (uniform noise on the initial pose, m
    and rad; default 2 mm / 2 mrad), ``with_obstacles=False`` to remove obstacle and vials from
    collision (for recording robot data), ``width``/``height`` of rendered images.
    ``reset(options={"initial_pose": pose})`` starts from a given pose: inside the robot's
    reachable box in robot mode, inside the observation volume in demonstration mode.
    """

    scene_file = "peg_insertion.xml"
    workspace_low = np.array([-0.25, -0.15, 0.0])
    workspace_high = np.array([0.25, 0.15, 0.23])
    initial_pose = np.array([RIGHT_VIAL[0], RIGHT_VIAL[1], 0.02, 0.0, 0.0, 0.0])
    target = np.array([LEFT_VIAL[0], LEFT_VIAL[1], VIAL_HEIGHT])

    def __init__(self, *, with_obstacles: bool = True, **kwargs: Any) -> None:
        self.with_obstacles = with_obstacles
        super().__init__(**kwargs)
        if not with_obstacles:
            for body in ("left_vial", "right_vial"):
                geoms = self.model.body_geomadr[self.model.body(body).id]
                count = self.model.body_geomnum[self.model.body(body).id]
                self._disable_geoms(range(geoms, geoms + count))
            self._disable_geoms([self.model.geom("obstacle").id])

    def _disable_geoms(self, ids: Any) -> None:
        for gid in ids:
            self.model.geom_contype[gid] = 0
            self.model.geom_conaffinity[gid] = 0
            self.model.geom_rgba[gid, 3] = 0.1

    def obstacle_geom_names(self) -> tuple[str, ...]:
        return ("obstacle",) if self.with_obstacles else ()

    def inserted(self, position: np.ndarray) -> bool:
        """Whether a tip position (3,) in m is inserted in the goal (left) vial."""
        clearance = VIAL_INNER_HALF_WIDTH - PEG_HALF_WIDTH
        return bool(
            abs(position[0] - LEFT_VIAL[0]) <= clearance
            and abs(position[1] - LEFT_VIAL[1]) <= clearance
            and position[2] <= VIAL_HEIGHT - INSERTION_DEPTH
        )

    def _reset_task(self, options: dict[str, Any]) -> None:
        self._inserted = self.inserted(self._pose[:3])

    def _update_task(self) -> tuple[bool, bool]:
        self._inserted = self.inserted(self._pose[:3])
        failed = self._violated or self._contact
        success = self._inserted and not failed
        if self.mode == "demonstration":
            return success, False
        return success, success or failed

    def _task_info(self) -> dict[str, Any]:
        return {"obstacle_contact": bool(self._contact), "inserted": bool(self._inserted)}


def feasible_reference(speed: float = 0.15, clearance_height: float = 0.19) -> ReferenceTrajectory:
    """A hand-made path that solves the task within the robot's limits.

    Up out of the right vial, over the wall with the tip at ``clearance_height`` (m, inside
    the workspace), down into the left vial, 10 mm past the success depth, and a pause
    there, as a person ends an insertion; segment durations from ``speed`` (m/s).
    """
    start = PegInsertionEnv.initial_pose
    bottom = VIAL_HEIGHT - INSERTION_DEPTH - 0.01
    above_right = [RIGHT_VIAL[0], RIGHT_VIAL[1], VIAL_HEIGHT + 0.03, 0, 0, 0]
    above_left = [LEFT_VIAL[0], LEFT_VIAL[1], VIAL_HEIGHT + 0.03, 0, 0, 0]
    # Above each vial the path repeats its waypoint: a pause (min_segment) that lets the
    # robot settle before moving along the vial's axis; at the bottom, the end of the motion.
    waypoints = np.array(
        [
            start,
            above_right,
            above_right,
            [0.05, 0.0, clearance_height, 0, 0, 0],
            [-0.05, 0.0, clearance_height, 0, 0, 0],
            above_left,
            above_left,
            [LEFT_VIAL[0], LEFT_VIAL[1], bottom, 0, 0, 0],
            [LEFT_VIAL[0], LEFT_VIAL[1], bottom, 0, 0, 0],
        ]
    )
    return ReferenceTrajectory.through(waypoints, speed=speed, min_segment=0.4)


def scripted_poses(rng: np.random.Generator, fps: float) -> np.ndarray:
    """One careful feasible demonstration (T, 6) at ``fps``: :func:`feasible_reference` with
    speed ~ U(:data:`SCRIPTED_SPEED`), clearance ~ U(:data:`SCRIPTED_CLEARANCE`) and the start
    shifted by ~ U(+-2 mm) in x and y, the shift fading out before the peg leaves the vial."""
    reference = feasible_reference(
        speed=rng.uniform(*SCRIPTED_SPEED), clearance_height=rng.uniform(*SCRIPTED_CLEARANCE)
    )
    start_shift = np.zeros(6)
    start_shift[:2] = rng.uniform(-SCRIPTED_START_NOISE, SCRIPTED_START_NOISE, 2)
    poses = reference.sample(fps)
    fade = np.clip(1.0 - np.arange(len(poses)) / (0.4 * fps), 0.0, 1.0)
    return poses + fade[:, None] * start_shift


SPEC = register_task(
    TaskSpec(
        name="peg",
        env_id="fabco/PegInsertion-v0",
        entry_point="fabco_envs.peg_insertion:PegInsertionEnv",
        max_episode_steps=300,
        text="insert the peg into the left vial without touching the obstacle",
        seed_code=1,
        feasible_reference=feasible_reference,
        scripted_poses=scripted_poses,
        robot_data_kwargs={"with_obstacles": False},
        scene_objects=("obstacle", "left_vial", "right_vial"),
        figure_views=((0, 2), (0, 1)),
        start_region=START_REGION,
    )
)
