"""Which robot an env is: its MJCF's hash, the arm's attachment and limits, and the check
that a saved description matches the current one."""

from __future__ import annotations

import hashlib
import json

from fabco_envs import arm as arm_module
from fabco_envs.arm import (
    ArmLimits,
    franka_assets_dir,
)
from fabco_envs.tasks import TaskSpec, current_task_id


# ----------------------------------------------------------------------------- the arm model
def is_arm_task(spec: TaskSpec) -> bool:
    """Whether the task's env is a v1 arm env (:class:`fabco_envs.arm_task_env.ArmTaskMixin`)."""
    from fabco_envs.arm_task_env import ArmTaskMixin

    return issubclass(spec.env_class, ArmTaskMixin)


def robot_description(spec: TaskSpec, arm_limits: ArmLimits | None = None) -> dict:
    """What a model trained on the task's robot data knows its robot by (JSON).

    For an arm task: the MJCF files (Gymnasium-Robotics' Franka), a sha256 over their bytes
    and the constants that attach the tool to them, the base placement and the arm's limits;
    for a v0 task: the scene file the floating tool lives in and its sha256.
    """
    env_class = spec.env_class
    if not is_arm_task(spec):
        from fabco_envs.task_env import ASSETS

        scene = ASSETS / env_class.scene_file
        return {
            "name": "floating tool (v0)",
            "env": spec.env_id,
            "mjcf": [scene.name],
            "mjcf_sha256": hashlib.sha256(scene.read_bytes()).hexdigest(),
        }
    folder = franka_assets_dir()
    files = ["assets.xml", "chain.xml"]
    digest = hashlib.sha256()
    for name in files:
        digest.update((folder / name).read_bytes())
    attach = {
        "block_centre_from_flange": arm_module.BLOCK_CENTRE_FROM_FLANGE,
        "peg_tip_from_block": arm_module.PEG_TIP_FROM_BLOCK,
        "finger_closed": arm_module.FINGER_CLOSED,
        "base_pos": list(env_class.arm_base_pos),
        "base_yaw": env_class.arm_base_yaw,
    }
    digest.update(json.dumps(attach, sort_keys=True).encode())
    return {
        "name": "Franka Emika Panda (gymnasium-robotics kitchen_franka)",
        "env": spec.env_id,
        "mjcf": [f"gymnasium_robotics/envs/assets/kitchen_franka/franka_assets/{f}" for f in files],
        "mjcf_sha256": digest.hexdigest(),
        "attach": attach,
        "arm_limits": json.loads(json.dumps((arm_limits or ArmLimits()).to_dict())),
    }


def robot_mismatch(saved: dict, current: dict) -> str | None:
    """One line naming how a saved :func:`robot_description` differs from ``current``, or None."""
    saved = {**saved, "env": current_task_id(saved.get("env"), warn=False)}
    for key in ("name", "env", "mjcf_sha256", "attach", "arm_limits"):
        if saved.get(key) != current.get(key):
            if key == "mjcf_sha256":
                return (
                    f"robot model hash {str(saved.get(key))[:12]} (installed "
                    f"{str(current.get(key))[:12]}: another MJCF or tool attachment)"
                )
            return f"robot {key} {saved.get(key)!r} (installed {current.get(key)!r})"
    return None
