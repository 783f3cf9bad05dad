"""Pre/post processors of ``act_fpl``: ACT's own (LeRobot's default pipeline pair)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies.act.processor_act import make_act_pre_post_processors
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from fabco_policies.lerobot_plugin.configuration_act_fpl import ACTFPLConfig


def make_act_fpl_pre_post_processors(
    config: ACTFPLConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """ACT's processors, unchanged (found by LeRobot's factory by name)."""
    return make_act_pre_post_processors(config, dataset_stats)
