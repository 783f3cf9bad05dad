"""Circle tracing (``fabco/CircleTracing-v0``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from fabco_envs.metrics import hausdorff_distance
from fabco_envs.task_env import FabcoTaskEnv
from fabco_envs.tasks import TaskSpec, register_task
from fabco_envs.tracking import ReferenceTrajectory

CIRCLE_CENTER = np.array([0.0, 0.0])
CIRCLE_RADIUS = 0.08
LAPS_REQUIRED = 5
HAUSDORFF_LIMIT = 0.03
TRACING_BAND = 0.03
"""Laps count only while the tip is this close (m) to the circle and this low above the table."""
START_REGION = ((-0.10, -0.10, 0.005), (0.10, 0.10, 0.05))
"""Where a person may start a demonstration (m): over the circle and its inside, up to 50 mm
above the table."""
SCRIPTED_SPEED = (0.12, 0.18)
"""Range of a scripted demonstration's tracing speed (m/s)."""


def drawn_circle(points: int = 360) -> np.ndarray:
    """The circle drawn on the table as (points, 3) positions in m."""
    angle = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    return np.column_stack(
        [
            CIRCLE_CENTER[0] + CIRCLE_RADIUS * np.cos(angle),
            CIRCLE_CENTER[1] + CIRCLE_RADIUS * np.sin(angle),
            np.zeros(points),
        ]
    )


class CircleTracingEnv(FabcoTaskEnv):
    """Trace the circle drawn on the table with the peg tip, five laps.

    The circle has its centre at the origin of the table (z = 0) and a radius of 80 mm; the
    workspace is 250 x 250 x 250 mm: x, y in [-0.125, 0.125], z in [0, 0.25] (m). The episode
    starts with the tip 10 mm above the circle's point at angle 0.

    **Action**, **observation**, **reward**, render modes and the robot/demonstration modes:
    as :class:`fabco_envs.PegInsertionEnv`; the target in ``environment_state`` is the
    circle's centre ``(0, 0, 0)``.

    **Laps**: the signed angle the tip sweeps around the centre, counted only while the tip
    is within 30 mm of the circle and at most 30 mm above the table; ``laps`` = whole turns.

    **Success**: five laps done, the tip never left the workspace, and the symmetric
    Hausdorff distance between the executed tip path and the reference paths is at most
    30 mm. The reference is the drawn circle unless the caller passes the demonstrated paths
    (``reference_paths=[(N, 3) arrays]`` as an env kwarg or a reset option).

    **Termination**: in robot mode when the fifth lap is done (success or failure by
    Hausdorff distance) or on leaving the workspace. In demonstration mode never: the
    demonstrator ends the demonstration (a person finishes the lap and lifts the pen);
    ``is_success`` stays as the fifth lap left it. Truncation: ``max_episode_steps``
    (600 = 30 s).

    **Info**: ``is_success``, ``workspace_violation`` (sticky), ``laps``, and, once the fifth
    lap is done, ``hausdorff`` (m).
    """

    scene_file = "circle_tracing.xml"
    workspace_low = np.array([-0.125, -0.125, 0.0])
    workspace_high = np.array([0.125, 0.125, 0.25])
    initial_pose = np.array([CIRCLE_CENTER[0] + CIRCLE_RADIUS, CIRCLE_CENTER[1], 0.01, 0, 0, 0])
    target = np.array([CIRCLE_CENTER[0], CIRCLE_CENTER[1], 0.0])

    def __init__(self, *, reference_paths: list[np.ndarray] | None = None, **kwargs: Any) -> None:
        self.reference_paths = self._checked_references(reference_paths)
        super().__init__(**kwargs)

    @staticmethod
    def _checked_references(paths: list[np.ndarray] | None) -> np.ndarray:
        if paths is None:
            return drawn_circle()
        arrays = [np.asarray(p, dtype=float) for p in paths]
        for i, path in enumerate(arrays):
            if path.ndim != 2 or path.shape[1] != 3 or len(path) == 0:
                raise ValueError(f"reference_paths[{i}] must be an (N, 3) array, got {path.shape}")
            if not np.all(np.isfinite(path)):
                raise ValueError(f"reference_paths[{i}] holds NaN or infinite values")
        if not arrays:
            raise ValueError("reference_paths is empty; pass None for the drawn circle")
        return np.concatenate(arrays)

    def reset_option_names(self) -> set[str]:
        return super().reset_option_names() | {"reference_paths"}

    def _reset_task(self, options: dict[str, Any]) -> None:
        if "reference_paths" in options:
            self.reference_paths = self._checked_references(options["reference_paths"])
        self._path = [self._pose[:3]]
        self._swept = 0.0
        self._laps = 0
        self._hausdorff: float | None = None
        self._completed = False
        self._last_angle = self._angle(self._path[0])

    @staticmethod
    def _angle(position: np.ndarray) -> float:
        offset = position[:2] - CIRCLE_CENTER
        return float(np.arctan2(offset[1], offset[0]))

    def _in_band(self, position: np.ndarray) -> bool:
        radius = np.linalg.norm(position[:2] - CIRCLE_CENTER)
        return bool(abs(radius - CIRCLE_RADIUS) <= TRACING_BAND and position[2] <= TRACING_BAND)

    def _update_task(self) -> tuple[bool, bool]:
        position = self._pose[:3]
        self._path.append(position)
        angle = self._angle(position)
        if self._in_band(position):
            self._swept += float(np.remainder(angle - self._last_angle + np.pi, 2 * np.pi) - np.pi)
        self._last_angle = angle
        self._laps = int(abs(self._swept) // (2 * np.pi))
        if self._laps >= LAPS_REQUIRED and self._hausdorff is None:
            self._hausdorff = hausdorff_distance(np.array(self._path), self.reference_paths)
            self._completed = self._hausdorff <= HAUSDORFF_LIMIT and not self._violated
            return self._completed, self.mode == "robot"
        if self.mode == "demonstration":
            return self._completed, False
        return False, self._violated

    def _task_info(self) -> dict[str, Any]:
        info: dict[str, Any] = {"laps": self._laps}
        if self._hausdorff is not None:
            info["hausdorff"] = self._hausdorff
        return info


def feasible_reference(speed: float = 0.15, laps: int = LAPS_REQUIRED) -> ReferenceTrajectory:
    """A hand-made path: down onto the circle, ``laps`` laps at ``speed`` (m/s), lift off.

    The tip traces 2 mm above the table; one lap takes ``2 pi r / speed`` seconds.
    """
    height = 0.002
    start = CircleTracingEnv.initial_pose
    per_lap = 16
    angle = np.linspace(0.0, 2 * np.pi * (laps + 0.1), per_lap * laps + 2)
    ring = np.column_stack(
        [
            CIRCLE_CENTER[0] + CIRCLE_RADIUS * np.cos(angle),
            CIRCLE_CENTER[1] + CIRCLE_RADIUS * np.sin(angle),
            np.full_like(angle, height),
            np.zeros((len(angle), 3)),
        ]
    )
    lift = ring[-1].copy()
    lift[2] = 0.03
    waypoints = np.vstack([start, ring, lift])
    return ReferenceTrajectory.through(waypoints, speed=speed, kind="cubic")


def scripted_poses(rng: np.random.Generator, fps: float) -> np.ndarray:
    """One careful feasible demonstration (T, 6) at ``fps``: :func:`feasible_reference` of
    five laps at a speed ~ U(:data:`SCRIPTED_SPEED`)."""
    return feasible_reference(speed=rng.uniform(*SCRIPTED_SPEED), laps=LAPS_REQUIRED).sample(fps)


SPEC = register_task(
    TaskSpec(
        name="circle",
        env_id="fabco/CircleTracing-v0",
        entry_point="fabco_envs.circle_tracing:CircleTracingEnv",
        max_episode_steps=600,
        text="trace the circle five times with the peg tip",
        seed_code=2,
        feasible_reference=feasible_reference,
        scripted_poses=scripted_poses,
        reference_paths_kwarg="reference_paths",
        scene_curve=drawn_circle,
        figure_views=((0, 1), (0, 2)),
        start_region=START_REGION,
    )
)
