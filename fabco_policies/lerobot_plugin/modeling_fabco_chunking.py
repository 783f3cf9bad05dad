"""``FabcoChunkingPolicy``: :class:`fabco_policies.policy.ChunkingPolicy` as a LeRobot policy.

Nothing is written twice: the network is ``ChunkingPolicy``'s (``self.model``), the loss is
:func:`fabco_policies.fpl_loss.weighted_chunk_l1` with the same corrective augmentation
(:func:`fabco_policies.fpl_loss.corrective_perturbation`), and ``select_action`` runs
:class:`fabco_policies.ensembling.TemporalEnsembler`, one per environment of the batch.

With a history (``config.history`` = h > 0) the network also sees the direction of travel
over the last h steps (:func:`fabco_policies.policy.window_features`): in training LeRobot
hands the policy each pose with the h before it (``observation_delta_indices``); in a rollout
the policy keeps each environment's last poses itself, the robot at rest before the first.

LeRobot's processors normalise the state and un-normalise the action
(:mod:`.processor_fabco_chunking`), with the statistics ``train.py policy`` uses. The same
statistics are also ``self.model``'s buffers (the augmentation works in physical units, and
they make ``model.safetensors`` a complete ``ChunkingPolicy``, which is how ``eval.py`` loads a
``lerobot-train`` checkpoint, :mod:`.conversion`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from fabco_policies.ensembling import TemporalEnsembler
from fabco_policies.fpl_loss import corrective_perturbation, weighted_chunk_l1
from fabco_policies.lerobot_plugin.configuration_fabco_chunking import FabcoChunkingConfig
from fabco_policies.lerobot_plugin.training_data import (
    batch_chunk_weights,
    normalization_stats,
    read_columns,
    read_sidecar,
    weight_table,
)
from fabco_policies.policy import ChunkingPolicy, window_features


class FabcoChunkingPolicy(PreTrainedPolicy):
    """The FABCO chunking policy for ``lerobot-train`` / ``lerobot-eval``.

    Args:
        config: the policy config (``input_features``/``output_features`` set by LeRobot).
        dataset_meta: the training dataset's ``LeRobotDatasetMetadata`` (``make_policy``
            passes it); from its root the policy reads the weight column (FPL), the
            normalisation statistics and the FABCO sidecar (task, robot limits). Without it
            (``from_pretrained`` for evaluation) the policy can act but not compute an FPL loss.
    """

    config_class = FabcoChunkingConfig
    name = "fabco_chunking"

    def __init__(
        self, config: FabcoChunkingConfig, dataset_meta: Any | None = None, **kwargs: Any
    ) -> None:
        super().__init__(config)
        config.validate_features()
        self.config: FabcoChunkingConfig = config
        state_dim = config.input_features[OBS_STATE].shape[0]
        action_dim = config.output_features[ACTION].shape[0]
        if dataset_meta is not None:
            sidecar = read_sidecar(dataset_meta.root)
            config.fps = float(dataset_meta.fps)
            config.task = sidecar.get("task", config.task)
            config.robot_limits = sidecar.get("robot_limits", config.robot_limits)
        self.model = ChunkingPolicy(
            state_dim=state_dim,
            action_dim=action_dim,
            k=config.chunk_size,
            hidden=config.hidden,
            newest_first=config.newest_first,
            fps=config.fps or 20.0,
            task=config.task,
            robot_limits=config.robot_limits,
            history=config.history,
        )
        self.register_buffer("weights_by_index", torch.zeros(0), persistent=False)
        if dataset_meta is not None:
            columns = read_columns(dataset_meta.root, config.weight_key)
            if config.use_fpl:
                if columns.weight is None:
                    raise ValueError(
                        f"{dataset_meta.root} has no {config.weight_key!r} column for FPL "
                        "(record it with fabco-dataset, or train with --policy.use_fpl=false)"
                    )
                self.weights_by_index = weight_table(columns, pad=config.chunk_size)
            stats = normalization_stats(columns, config.use_fpl)
            self.model.set_normalization(
                stats[OBS_STATE]["mean"],
                stats[OBS_STATE]["std"],
                stats[ACTION]["mean"],
                stats[ACTION]["std"],
            )
        noise = [config.corrective_noise_position] * 3 + [config.corrective_noise_rotation] * 3
        self.register_buffer("noise_std", torch.tensor(noise[:state_dim]), persistent=False)
        self._ensemblers: list[TemporalEnsembler] = []
        self._windows: Tensor | None = None  # (B, h+1, S): each environment's last poses

    def get_optim_params(self) -> Any:
        return self.model.parameters()

    def reset(self) -> None:
        """Forget earlier predictions and poses (LeRobot calls this at the start of every
        episode)."""
        self._ensemblers = []
        self._windows = None

    def _direction(self, window: Tensor) -> Tensor:
        """The direction of travel (B, 3) over normalised pose windows (B, h+1, S), oldest
        first, measured on the poses in m and rad."""
        poses = (window * self.model.state_std + self.model.state_mean).detach().cpu().numpy()
        features = window_features(poses, self.model.fps)
        return torch.from_numpy(features[:, self.model.state_dim :]).to(window)

    def _window(self, state: Tensor) -> Tensor:
        """Normalised states (B, h+1, S) as they are, or (B, S) at rest (the pose repeated)."""
        if state.ndim == 3:
            return state
        return state[:, None].expand(-1, self.config.history + 1, -1)

    def chunk_weights(self, batch: dict[str, Tensor]) -> Tensor:
        """The loss weights (B, k) of a preprocessed batch: w[index + i] (FPL) or 1, times
        the padding mask ``action_is_pad``."""
        return batch_chunk_weights(self.weights_by_index, batch, self.config.use_fpl)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """FPL loss of a preprocessed batch (normalised ``observation.state`` (B, S),
        ``action`` (B, k, A), ``action_is_pad`` (B, k), ``index`` (B,))."""
        state, target = batch[OBS_STATE], batch[ACTION]
        weights = self.chunk_weights(batch)
        pose = state[:, -1] if state.ndim == 3 else state
        if self.training and self.config.corrective:
            pose, target = corrective_perturbation(
                pose,
                target,
                self.model.state_std,
                self.model.action_std,
                self.noise_std,
                self.config.correction_gain,
            )
        inputs = pose
        if self.config.history:
            direction = self._direction(self._window(state))
            if self.training and self.config.direction_noise > 0:
                direction = direction + torch.randn_like(direction) * self.config.direction_noise
            inputs = torch.cat([pose, direction], dim=-1)
        loss, _, _ = weighted_chunk_l1(self.model(inputs), target, weights)
        return loss, {"l1_loss": loss.item(), "weight_sum": float(weights.sum())}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        """Normalised state (B, S), or with a history its window (B, h+1, S) (a state alone
        is at rest), -> normalised chunk (B, k, A)."""
        state = batch[OBS_STATE]
        if not self.config.history:
            return self.model(state)
        window = self._window(state)
        return self.model(torch.cat([window[:, -1], self._direction(window)], dim=-1))

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        """Normalised state (B, S) -> the temporally ensembled normalised action (B, A)."""
        self.eval()
        state = batch[OBS_STATE]
        if self.config.history:
            if self._windows is None or self._windows.shape[0] != state.shape[0]:
                self._windows = self._window(state).clone()
            self._windows = torch.cat([self._windows[:, 1:], state[:, None]], dim=1)
            batch = {**batch, OBS_STATE: self._windows}
        chunks = self.predict_action_chunk(batch)
        if len(self._ensemblers) != chunks.shape[0]:
            self._ensemblers = [
                TemporalEnsembler(self.config.chunk_size, chunks.shape[2], self.config.newest_first)
                for _ in range(chunks.shape[0])
            ]
        rows = chunks.cpu().double().numpy()
        actions = np.stack([e.update(row) for e, row in zip(self._ensemblers, rows, strict=True)])
        return torch.from_numpy(actions).to(dtype=chunks.dtype, device=chunks.device)
