"""Pre/post processors of ``fabco_chunking``: LeRobot's default pipeline pair (rename, batch,
device, normalise; un-normalise, to CPU) with ``train.py policy``'s statistics.

The state and action statistics are not the dataset's ``stats.json`` ones but FABCO's
(:func:`fabco_policies.lerobot_plugin.training_data.normalization_stats`): weighted by w_t when
FPL is on, and with the std floored in physical units (5 mm, 50 mrad) so that a component the
demonstrations keep constant does not blow the robot's small deviations up. They are saved with
the processors (``policy_preprocessor*.safetensors``) like any LeRobot normaliser's.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    make_default_pre_post_processors,
)

from fabco_policies.lerobot_plugin.configuration_fabco_chunking import FabcoChunkingConfig
from fabco_policies.lerobot_plugin.training_data import normalization_stats, read_columns


def fabco_stats(
    config: Any, dataset_stats: dict[str, dict[str, Any]] | None, dataset_meta: Any | None
) -> dict[str, dict[str, Any]] | None:
    """``dataset_stats`` with FABCO's state/action mean and std when the dataset is known.

    ``dataset_meta`` falls back to the metadata ``make_policy`` leaves on the config
    (``_runtime_dataset_meta``; ``lerobot-train`` builds the policy before its processors
    and passes them only ``dataset_stats``).
    """
    meta = dataset_meta or getattr(config, "_runtime_dataset_meta", None)
    if meta is None:
        return dataset_stats
    ours = normalization_stats(read_columns(meta.root, config.weight_key), config.use_fpl)
    stats = {key: dict(value) for key, value in (dataset_stats or {}).items()}
    for key, value in ours.items():
        stats.setdefault(key, {}).update(value)
    return stats


def make_fabco_chunking_pre_post_processors(
    config: FabcoChunkingConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    dataset_meta: Any | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """The processors of a ``fabco_chunking`` policy (found by LeRobot's factory by name)."""
    stats = fabco_stats(config, dataset_stats, dataset_meta)
    return make_default_pre_post_processors(config, stats, normalizer_device=config.device)
