"""Any LeRobot checkpoint as a FABCO evaluator policy (``select_action(pose) -> twist``).

:func:`fabco_policies.evaluation.evaluate_policy` rolls out an object with ``task``, ``fps``,
``robot_limits``, ``reset()`` and ``select_action(pose)``; :class:`LeRobotRunner` gives a
LeRobot policy (ACT, ACT-FPL, ``fabco_chunking``) that interface: it builds LeRobot's
observation batch (``observation.state`` = the pose, ``observation.environment_state`` = the
task's target, as ``--env.type=fabco`` gives it), runs the checkpoint's own pre/post processors
and the policy's ``select_action``, so the rollout and its Hausdorff distance are computed
exactly as for FABCO's own policies.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

# Imported for their registration of --policy.type=fabco_chunking and act_fpl.
from fabco_policies.lerobot_plugin import configuration_act_fpl, configuration_fabco_chunking

__all__ = ["LeRobotRunner", "configuration_act_fpl", "configuration_fabco_chunking"]


class LeRobotRunner:
    """A LeRobot checkpoint folder (``.../pretrained_model``) run one pose at a time (CPU).

    Args:
        checkpoint: the folder ``lerobot-train`` wrote.
        task: the Gymnasium env id it is evaluated on (its target is the environment state).
        fps: the control rate the policy was trained for (Hz).
        robot_limits: the robot limits of the rollouts, as a dict (None: the env's default).
    """

    def __init__(
        self,
        checkpoint: str | Path,
        task: str,
        fps: float = 20.0,
        robot_limits: dict[str, Any] | None = None,
    ) -> None:
        config = PreTrainedConfig.from_pretrained(checkpoint)
        config.device = "cpu"
        self.policy = get_policy_class(config.type).from_pretrained(checkpoint, config=config)
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config, pretrained_path=str(checkpoint)
        )
        self.task, self.fps, self.robot_limits = task, float(fps), robot_limits
        env = gym.make(task)
        self._target = np.asarray(env.unwrapped.target, dtype=np.float32)
        env.close()

    def reset(self) -> None:
        """Start a new episode (clears the policy's queue or ensembler)."""
        self.policy.reset()

    def select_action(self, state: np.ndarray) -> np.ndarray:
        """Pose (6,) in m/rad -> twist (6,) in m/s, rad/s (float64)."""
        batch = {
            OBS_STATE: torch.as_tensor(np.asarray(state, dtype=np.float32)),
            OBS_ENV_STATE: torch.from_numpy(self._target),
        }
        with torch.inference_mode():
            action = self.policy.select_action(self.preprocessor(batch))
            action = self.postprocessor(action)
        return action.reshape(-1).double().numpy()
