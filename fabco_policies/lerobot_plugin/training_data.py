"""What the LeRobot plugin policies read from a FABCO dataset on disk, besides LeRobot's batches.

``lerobot-train`` hands a policy only ``observation.*`` and ``action`` at their delta
timestamps (``datasets/factory.py:resolve_delta_timestamps``), and its preprocessor keeps only
``*_is_pad`` and a fixed set of bookkeeping keys (``index``, ``episode_index``, ...): the
``weight`` column never reaches ``forward``. FPL needs the weights of the k steps a chunk
covers, so the policies read the column once, when ``make_policy`` builds them with the
dataset's metadata, into a table indexed by LeRobot's global frame ``index``;
``weight[index + i]`` is the weight of chunk step i (LeRobot keeps each episode's indices
contiguous, checked here; steps past the episode's end are ``action_is_pad``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import torch

from fabco_datasets import episodes
from fabco_policies.training import weighted_stats


@dataclass(frozen=True)
class DatasetColumns:
    """The columns of a LeRobot dataset the plugin uses, over all its episodes.

    Attributes:
        index: global frame index (N,).
        episode_index: episode of each frame (N,).
        state: ``observation.state`` (N, S), m and rad for FABCO.
        action: ``action`` (N, A), m/s and rad/s for FABCO.
        weight: the FPL weight column (N,), or None when the dataset has none.
    """

    index: np.ndarray
    episode_index: np.ndarray
    state: np.ndarray
    action: np.ndarray
    weight: np.ndarray | None


def read_columns(root: str | Path, weight_key: str = "weight") -> DatasetColumns:
    """Read the frames of the LeRobot v3.0 dataset at ``root`` (its ``data/*/*.parquet``).

    Raises ``ValueError`` when an episode's frame indices are not contiguous.
    """
    files = sorted(Path(root).glob("data/*/*.parquet"))
    if not files:
        raise ValueError(f"{root}: no data/*/*.parquet files (not a LeRobot v3.0 dataset)")
    tables = [pq.read_table(f) for f in files]
    has_weight = all(weight_key in t.column_names for t in tables)

    def column(name: str) -> np.ndarray:
        values = np.concatenate([t.column(name).to_numpy(zero_copy_only=False) for t in tables])
        return np.stack(values).astype(np.float32) if values.dtype == object else values

    index = column("index").astype(np.int64)
    episode = column("episode_index").astype(np.int64)
    order = np.argsort(index, kind="stable")
    index, episode = index[order], episode[order]
    for ep in np.unique(episode):
        ix = index[episode == ep]
        if np.any(np.diff(ix) != 1):
            raise ValueError(f"{root}: episode {ep} has non-contiguous frame indices")
    weight = column(weight_key).astype(np.float32).reshape(-1)[order] if has_weight else None
    return DatasetColumns(
        index=index,
        episode_index=episode,
        state=column("observation.state")[order],
        action=column("action")[order],
        weight=weight,
    )


def weight_table(columns: DatasetColumns, pad: int) -> torch.Tensor:
    """Dense weights by global index, float32 (max index + 1 + pad,); unknown indices are 0.

    ``pad`` (>= the chunk length) keeps ``index + i`` in range for the last frames.
    """
    if columns.weight is None:
        raise ValueError("the dataset has no weight column")
    if not np.all(np.isfinite(columns.weight)) or np.any(columns.weight < 0):
        raise ValueError("weights must be finite and >= 0")
    table = np.zeros(int(columns.index.max()) + 1 + pad, dtype=np.float32)
    table[columns.index] = columns.weight
    return torch.from_numpy(table)


def chunk_weights(table: torch.Tensor, index: torch.Tensor, is_pad: torch.Tensor) -> torch.Tensor:
    """Weights (B, k) of the chunk steps of a batch: ``table[index + i]``, 0 where padded.

    Args:
        table: :func:`weight_table` (on the batch's device).
        index: LeRobot's global frame index of each sample (B,).
        is_pad: ``action_is_pad`` (B, k), True past the episode's end.
    """
    k = is_pad.shape[1]
    steps = index.long().reshape(-1, 1) + torch.arange(k, device=index.device)
    if int(steps.max()) >= table.numel():
        raise ValueError(
            f"frame index {int(index.max())} is beyond the weight table of the training dataset"
        )
    return table[steps] * (~is_pad.bool()).to(table.dtype)


def normalization_stats(columns: DatasetColumns, fpl: bool) -> dict[str, dict[str, np.ndarray]]:
    """``{"observation.state": {"mean", "std"}, "action": {...}}`` as ``train.py policy`` computes
    them (:func:`fabco_policies.training.weighted_stats`): from the steps with weight
    > 0, weighted, when ``fpl``, from every step otherwise; std floored in physical units."""
    if fpl:
        if columns.weight is None:
            raise ValueError("FPL needs the dataset's weight column")
        w = columns.weight.astype(np.float64)
        if not w.sum() > 0:
            raise ValueError(
                "every training weight is zero: feasibility-aware policy learning rejects all "
                "demonstrations (train with --policy.use_fpl=false, or record feasible ones)"
            )
    else:
        w = np.ones(len(columns.index))
    s_mean, s_std = weighted_stats(columns.state, w)
    a_mean, a_std = weighted_stats(columns.action, w)
    return {
        "observation.state": {"mean": s_mean, "std": s_std},
        "action": {"mean": a_mean, "std": a_std},
    }


def read_sidecar(root: str | Path) -> dict[str, Any]:
    """The dataset's FABCO sidecar (:func:`fabco_datasets.episodes.read_sidecar`: the file, or
    what its ``fabco.episode`` records give), ``{}`` for a plain LeRobot dataset."""
    try:
        return episodes.read_sidecar(root)
    except FileNotFoundError:
        return {}


def batch_chunk_weights(table: torch.Tensor, batch: dict, use_fpl: bool) -> torch.Tensor:
    """A plugin policy's loss weights (B, k) for a preprocessed ``batch``: w[index + i]
    (:func:`chunk_weights`) when ``use_fpl``, else 1, times the padding mask
    ``action_is_pad``. Raises ``ValueError`` for FPL without the dataset's weight column."""
    is_pad = batch["action_is_pad"]
    if not use_fpl:
        return (~is_pad.bool()).float()
    if table.numel() == 0:
        raise ValueError(
            "FPL needs the training dataset's weight column: build the policy with the "
            "dataset's metadata (lerobot-train does), or set use_fpl=False"
        )
    return chunk_weights(table, batch["index"], is_pad)
