"""``ACTFPLPolicy``: LeRobot's ACT whose L1 loss is weighted per chunk step by w_t.

ACT's loss masks the chunk steps past an episode's end (``action_is_pad``) and averages the L1
error over the remaining entries. FPL multiplies that mask by the training weight of each
chunk step, ``w[index + i]`` (:mod:`.training_data`), and averages over the weighted entries:
:func:`fabco_policies.fpl_loss.weighted_chunk_l1`, which with the plain padding mask is ACT's
L1 term exactly. The network, the KL term, action selection and everything else are ACT's.

Why not LeRobot's ``--sample_weighting`` seam: its weights are per sample (one per batch row),
its types are a closed list (``rabc``, ``uniform``) and ACT's ``forward`` has no
``reduction="none"``; FPL needs one weight per chunk step.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.utils.constants import ACTION, OBS_IMAGES
from torch import Tensor

from fabco_policies.fpl_loss import weighted_chunk_l1
from fabco_policies.lerobot_plugin.configuration_act_fpl import ACTFPLConfig
from fabco_policies.lerobot_plugin.training_data import (
    batch_chunk_weights,
    read_columns,
    weight_table,
)


class ACTFPLPolicy(ACTPolicy):
    """ACT trained with the FPL loss.

    Args:
        config: the ACT-FPL config.
        dataset_meta: the training dataset's ``LeRobotDatasetMetadata`` (``make_policy`` passes
            it); its weight column is read once. Not needed to act.
    """

    config_class = ACTFPLConfig
    name = "act_fpl"

    def __init__(
        self, config: ACTFPLConfig, dataset_meta: Any | None = None, **kwargs: Any
    ) -> None:
        super().__init__(config, **kwargs)
        self.register_buffer("weights_by_index", torch.zeros(0), persistent=False)
        if dataset_meta is not None and config.use_fpl:
            columns = read_columns(dataset_meta.root, config.weight_key)
            if columns.weight is None:
                raise ValueError(
                    f"{dataset_meta.root} has no {config.weight_key!r} column for FPL "
                    "(train with --policy.use_fpl=false, or --policy.type=act)"
                )
            self.weights_by_index = weight_table(columns, pad=config.chunk_size)

    def chunk_weights(self, batch: dict[str, Tensor]) -> Tensor:
        """The loss weights (B, chunk_size): w[index + i] (FPL) or 1, times ACT's padding mask."""
        return batch_chunk_weights(self.weights_by_index, batch, self.config.use_fpl)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """ACT's forward with the L1 term weighted by :meth:`chunk_weights`."""
        if self.config.image_features:
            batch = dict(batch)
            batch[OBS_IMAGES] = [batch[key] for key in self.config.image_features]

        actions_hat, (mu_hat, log_sigma_x2_hat) = self.model(batch)
        l1_loss, _, _ = weighted_chunk_l1(actions_hat, batch[ACTION], self.chunk_weights(batch))

        loss_dict = {"l1_loss": l1_loss.item()}
        if self.config.use_vae and log_sigma_x2_hat is not None:
            kld = -0.5 * (1 + log_sigma_x2_hat - mu_hat.pow(2) - log_sigma_x2_hat.exp())
            mean_kld = kld.sum(-1).mean()
            loss_dict["kld_loss"] = mean_kld.item()
            loss = l1_loss + mean_kld * self.config.kl_weight
        else:
            loss = l1_loss
        return loss, loss_dict
