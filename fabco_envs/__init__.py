"""Gymnasium + MuJoCo environments of the FABCO tasks, with a robot that has real limits.

``import fabco_envs`` registers every task the package ships (one :class:`TaskSpec` per
task module, see :mod:`fabco_envs.tasks`): ``fabco/PegInsertion-v0`` and
``fabco/CircleTracing-v0``; ``gymnasium.make("fabco_envs:fabco/PegInsertion-v0")`` imports
it on demand.
"""

from __future__ import annotations

from fabco_envs import circle_tracing, peg_insertion
from fabco_envs.circle_tracing import CircleTracingEnv
from fabco_envs.peg_insertion import PegInsertionEnv
from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import TASKS, TaskSpec, register_task, task_ids, task_spec
from fabco_envs.tracking import ReferenceTrajectory, TrackingPolicy, random_reference

PEG_INSERTION_ID = peg_insertion.SPEC.env_id
CIRCLE_TRACING_ID = circle_tracing.SPEC.env_id
ENV_IDS = (PEG_INSERTION_ID, CIRCLE_TRACING_ID)
"""The tasks this package ships (:func:`task_ids` also lists tasks registered later)."""

__all__ = [
    "CIRCLE_TRACING_ID",
    "ENV_IDS",
    "PEG_INSERTION_ID",
    "TASKS",
    "CircleTracingEnv",
    "PegInsertionEnv",
    "ReferenceTrajectory",
    "RobotLimits",
    "TaskSpec",
    "TrackingPolicy",
    "random_reference",
    "register_task",
    "task_ids",
    "task_spec",
]
