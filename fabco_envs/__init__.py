"""Gymnasium + MuJoCo environments of the FABCO tasks, with a robot that has real limits.

``import fabco_envs`` registers every task the package ships (one :class:`TaskSpec` per
task module, see :mod:`fabco_envs.tasks`): ``fabco/PegInsertion-v0`` and
``fabco/CircleTracing-v0`` (the floating tool), and ``fabco/PegInsertionArm-v0`` and
``fabco/CircleTracingArm-v0``, the same tasks with a Franka Panda arm
(:mod:`fabco_envs.arm_task_env`); ``gymnasium.make("fabco_envs:fabco/PegInsertion-v0")``
imports it on demand.
"""

from __future__ import annotations

from fabco_envs import arm_task_env, circle_tracing, peg_insertion
from fabco_envs.arm import ArmLimits
from fabco_envs.arm_task_env import CircleTracingArmEnv, PegInsertionArmEnv
from fabco_envs.circle_tracing import CircleTracingEnv
from fabco_envs.peg_insertion import PegInsertionEnv
from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import (
    RENAMED_TASK_IDS,
    TASKS,
    TaskSpec,
    current_task_id,
    register_task,
    task_ids,
    task_spec,
)
from fabco_envs.tracking import ReferenceTrajectory, TrackingPolicy, random_reference

PEG_INSERTION_ID = peg_insertion.SPEC.env_id
CIRCLE_TRACING_ID = circle_tracing.SPEC.env_id
ENV_IDS = (PEG_INSERTION_ID, CIRCLE_TRACING_ID)
"""The tasks this package ships (:func:`task_ids` also lists tasks registered later)."""
PEG_INSERTION_ARM_ID = arm_task_env.PEG_ARM_SPEC.env_id
CIRCLE_TRACING_ARM_ID = arm_task_env.CIRCLE_ARM_SPEC.env_id
ARM_ENV_IDS = (PEG_INSERTION_ARM_ID, CIRCLE_TRACING_ARM_ID)
"""The same tasks with the Franka arm (v1)."""

__all__ = [
    "ARM_ENV_IDS",
    "CIRCLE_TRACING_ARM_ID",
    "CIRCLE_TRACING_ID",
    "ENV_IDS",
    "PEG_INSERTION_ARM_ID",
    "PEG_INSERTION_ID",
    "RENAMED_TASK_IDS",
    "TASKS",
    "ArmLimits",
    "CircleTracingArmEnv",
    "CircleTracingEnv",
    "PegInsertionArmEnv",
    "PegInsertionEnv",
    "ReferenceTrajectory",
    "RobotLimits",
    "TaskSpec",
    "TrackingPolicy",
    "current_task_id",
    "random_reference",
    "register_task",
    "task_ids",
    "task_spec",
]
