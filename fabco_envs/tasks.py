"""One spec per task: everything task-specific that the rest of the toolkit looks up.

A task lives in one module: its env class (a :class:`fabco_envs.task_env.FabcoTaskEnv`) and
a :class:`TaskSpec`, handed to :func:`register_task`, which also registers the Gymnasium id.
Robot data, scripted demonstrations, recording sessions, evaluation, figures and the study
find what they need with :func:`task_spec`; nothing else branches on the task. The two
tasks the package ships are in :mod:`fabco_envs.peg_insertion` and
:mod:`fabco_envs.circle_tracing`; a third one is a module of the same shape.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium.envs.registration import parse_env_id, register, registry

if TYPE_CHECKING:
    from fabco_envs.robot import RobotLimits
    from fabco_envs.task_env import FabcoTaskEnv
    from fabco_envs.tracking import ReferenceTrajectory


DEFAULT_START_HALF_WIDTH = 0.05
"""Half-width (m) of a task's default start region around its initial tip position."""


@dataclass(frozen=True, eq=False)
class TaskSpec:
    """What the toolkit knows about one task.

    Attributes:
        name: the one short name (CLI flags, folder names, study tables), e.g. ``"peg"``.
        env_id: the Gymnasium id, e.g. ``"fabco/PegInsertion-v0"``.
        entry_point: ``"module:Class"`` of the env class.
        max_episode_steps: the registered time limit (steps at 20 Hz).
        text: the task description LeRobot stores with every frame.
        seed_code: the task's word in the seeds of simulated subjects (keeps tasks apart).
        feasible_reference: ``(**kwargs) -> ReferenceTrajectory``, a hand-made path that
            solves the task within the robot's limits.
        scripted_poses: ``(rng, fps) -> (T, 6) poses``: one careful, feasible demonstration
            with per-demonstration variation (:mod:`fabco_demonstrators.scripted` adds the
            motion-capture noise).
        robot_data_kwargs: env kwargs of the robot env that records robot data (e.g. the
            obstacles out of collision).
        reference_paths_kwarg: the env kwarg through which success is judged against the
            demonstrated paths (circle tracing: ``"reference_paths"``), or None.
        scene_objects: bodies or geoms of the MJCF that figures draw (their box geoms,
            with the model's colours; geometry read from the compiled model, never retyped).
        scene_curve: ``() -> (N, 3)`` positions of a drawn curve figures show, or None.
        figure_views: the planes (pairs of 0, 1, 2 for x, y, z) of the path figures, the
            most telling first.
        subjects_of: the short name of the task whose simulated subjects demonstrate this
            one (the same people, drawn with that task's seed code), or None for its own;
            e.g. the arm's peg insertion is demonstrated by the peg insertion's subjects.
        estimator: the feasibility estimator dynamics models of this task are trained with
            (:class:`fabco_dynamics.models.DynamicsModels`): ``"fabco"`` (box and norm
            priors, the floating v0 robot) or ``"kinematic"`` (the arm's own model, v1).
        response_time_constant: the time constant (s) of the robot's first-order response
            from a commanded twist to motion, for commands computed from poses
            (:func:`fabco_feasibility.robot_prior.demonstration_commands`); None: the robot
            limits' command lag plus the servo's (the floating v0 robot).
        start_region: ``((x, y, z) low, (x, y, z) high)`` (m): the box that suggested start
            poses and wide evaluations draw tip positions from (a person can start there);
            None: :data:`DEFAULT_START_HALF_WIDTH` around the initial pose, inside the
            workspace (:attr:`start_box`).
    """

    name: str
    env_id: str
    entry_point: str
    max_episode_steps: int
    text: str
    seed_code: int
    feasible_reference: Callable[..., ReferenceTrajectory]
    scripted_poses: Callable[[np.random.Generator, float], np.ndarray]
    robot_data_kwargs: Mapping[str, Any] = field(default_factory=dict)
    reference_paths_kwarg: str | None = None
    scene_objects: tuple[str, ...] = ()
    scene_curve: Callable[[], np.ndarray] | None = None
    figure_views: tuple[tuple[int, int], ...] = ((0, 2), (0, 1))
    subjects_of: str | None = None
    estimator: str = "fabco"
    response_time_constant: float | None = None
    start_region: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    @cached_property
    def env_class(self) -> type[FabcoTaskEnv]:
        """The env class named by ``entry_point``."""
        module, _, attr = self.entry_point.partition(":")
        return getattr(importlib.import_module(module), attr)

    @property
    def workspace(self) -> tuple[np.ndarray, np.ndarray]:
        """The task workspace's corners ``(low, high)``, each (3,) in m."""
        return self.env_class.workspace_low, self.env_class.workspace_high

    def robot_volume(self, limits: RobotLimits) -> np.ndarray:
        """The box (2, 3) ``[low, high]`` (m) the tool's positions can lie in with ``limits``
        (robot data, the dynamics models' operating box): the env class's ``robot_volume``."""
        return self.env_class.robot_volume(limits)

    @property
    def start_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The start region's corners ``(low, high)``, each (3,) in m (see ``start_region``)."""
        if self.start_region is not None:
            low, high = (np.asarray(c, dtype=float) for c in self.start_region)
            return low, high
        start = np.asarray(self.env_class.initial_pose, dtype=float)[:3]
        low, high = self.workspace
        return (
            np.maximum(start - DEFAULT_START_HALF_WIDTH, low),
            np.minimum(start + DEFAULT_START_HALF_WIDTH, high),
        )

    @property
    def fps(self) -> float:
        """The control and dataset rate (Hz)."""
        return float(self.env_class.metadata["render_fps"])


_TASKS: dict[str, TaskSpec] = {}
TASKS: Mapping[str, TaskSpec] = MappingProxyType(_TASKS)
"""Registered tasks by env id (read-only view; add with :func:`register_task`)."""
RENAMED_TASK_IDS: Mapping[str, str] = MappingProxyType(
    {
        "fabco/PegInsertion-v1": "fabco/PegInsertionArm-v0",
        "fabco/CircleTracing-v1": "fabco/CircleTracingArm-v0",
    }
)
"""Old env ids -> the ids the same tasks have now. Datasets, models and results saved before
the rename name the old ones; Gymnasium does not know them (``docs/decisions/0010``)."""


def register_task(spec: TaskSpec) -> TaskSpec:
    """Register ``spec`` (and its Gymnasium id, unless registered); return it.

    Raises:
        ValueError: another task has the same name, env id, seed code or Gymnasium name (the
            id without its ``-vN``: Gymnasium takes two such ids for versions of one env and
            warns on every make of the older).
    """
    for other in _TASKS.values():
        if other.env_id == spec.env_id:
            if other is spec:
                return spec
            raise ValueError(f"task {spec.env_id!r} is already registered")
        if other.name == spec.name or other.seed_code == spec.seed_code:
            raise ValueError(
                f"task {spec.env_id!r} shares its name or seed code with {other.env_id!r}"
            )
        if parse_env_id(other.env_id)[:2] == parse_env_id(spec.env_id)[:2]:
            raise ValueError(
                f"task {spec.env_id!r} would be another version of {other.env_id!r}; "
                "give it a Gymnasium name of its own"
            )
    _TASKS[spec.env_id] = spec
    if spec.env_id not in registry:
        register(
            id=spec.env_id, entry_point=spec.entry_point, max_episode_steps=spec.max_episode_steps
        )
    return spec


def current_task_id(task: str, *, warn: bool = True, stacklevel: int = 2) -> str:
    """``task``, or the env id it has now if it is an old id of :data:`RENAMED_TASK_IDS`
    (then, with ``warn``, a ``FutureWarning`` naming both, attributed ``stacklevel`` frames
    up). Anything that is not an old id comes back as it is."""
    new = RENAMED_TASK_IDS.get(task) if isinstance(task, str) else None
    if new is None or not warn:
        return task if new is None else new
    warnings.warn(
        f"task id {task!r} is renamed {new!r}: read as the new id here; "
        "gymnasium.make accepts only the new one",
        FutureWarning,
        stacklevel=stacklevel,
    )
    return new


def task_spec(task: TaskSpec | str) -> TaskSpec:
    """The spec of ``task``: its env id or its short name; a spec comes back unchanged (so
    an entry point resolves its task once and passes the spec down); an old id of
    :data:`RENAMED_TASK_IDS` gives the renamed task's spec, with a ``FutureWarning``.

    Raises:
        ValueError: no such task, naming the known ones.
    """
    if isinstance(task, TaskSpec):
        return task
    task = current_task_id(task, stacklevel=3)
    if task in _TASKS:
        return _TASKS[task]
    for spec in _TASKS.values():
        if spec.name == task:
            return spec
    known = ", ".join(f"{s.name} ({s.env_id})" for s in _TASKS.values())
    raise ValueError(f"unknown task {task!r}; known: {known}")


def task_ids() -> tuple[str, ...]:
    """The env ids of every registered task."""
    return tuple(_TASKS)
