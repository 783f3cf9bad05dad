"""Gymnasium + MuJoCo environments of the FABCO tasks, with a robot that has real limits.

``import fabco_envs`` registers ``fabco/PegInsertion-v0`` and ``fabco/CircleTracing-v0`` (the
floating tool) and their ``-v1`` versions with a Franka Panda arm (:mod:`fabco_envs.arm_task_env`);
``gymnasium.make("fabco_envs:fabco/PegInsertion-v0")`` imports it on demand.
"""

from __future__ import annotations

import warnings

from gymnasium.envs.registration import register, registry

from fabco_envs.arm import ArmLimits
from fabco_envs.arm_task_env import CircleTracingArmEnv, PegInsertionArmEnv
from fabco_envs.circle_tracing import CircleTracingEnv
from fabco_envs.peg_insertion import PegInsertionEnv
from fabco_envs.robot import RobotLimits
from fabco_envs.tracking import ReferenceTrajectory, TrackingPolicy, random_reference

PEG_INSERTION_ID = "fabco/PegInsertion-v0"
CIRCLE_TRACING_ID = "fabco/CircleTracing-v0"
ENV_IDS = (PEG_INSERTION_ID, CIRCLE_TRACING_ID)
PEG_INSERTION_ARM_ID = "fabco/PegInsertion-v1"
CIRCLE_TRACING_ARM_ID = "fabco/CircleTracing-v1"
ARM_ENV_IDS = (PEG_INSERTION_ARM_ID, CIRCLE_TRACING_ARM_ID)
ENV_CLASSES = {
    PEG_INSERTION_ID: PegInsertionEnv,
    CIRCLE_TRACING_ID: CircleTracingEnv,
    PEG_INSERTION_ARM_ID: PegInsertionArmEnv,
    CIRCLE_TRACING_ARM_ID: CircleTracingArmEnv,
}

for _env_id, _entry, _steps in (
    (PEG_INSERTION_ID, "fabco_envs.peg_insertion:PegInsertionEnv", 300),
    (CIRCLE_TRACING_ID, "fabco_envs.circle_tracing:CircleTracingEnv", 600),
    (PEG_INSERTION_ARM_ID, "fabco_envs.arm_task_env:PegInsertionArmEnv", 300),
    (CIRCLE_TRACING_ARM_ID, "fabco_envs.arm_task_env:CircleTracingArmEnv", 600),
):
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry, max_episode_steps=_steps)

# v0 (the floating tool) is not deprecated by v1 (the arm): both stay, so committed v0 results
# reproduce. Gymnasium would otherwise warn on every make of a -v0 id.
warnings.filterwarnings(
    "ignore", message=r".*fabco/\w+-v0 is out of date", category=DeprecationWarning
)

__all__ = [
    "ARM_ENV_IDS",
    "CIRCLE_TRACING_ARM_ID",
    "CIRCLE_TRACING_ID",
    "ENV_CLASSES",
    "ENV_IDS",
    "PEG_INSERTION_ARM_ID",
    "PEG_INSERTION_ID",
    "ArmLimits",
    "CircleTracingArmEnv",
    "CircleTracingEnv",
    "PegInsertionArmEnv",
    "PegInsertionEnv",
    "ReferenceTrajectory",
    "RobotLimits",
    "TrackingPolicy",
    "random_reference",
]
