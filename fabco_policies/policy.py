"""Action-chunking policy π(s_t) -> [a_t … a_{t+k-1}] with temporal ensembling at run time.

The network is five fully connected layers (ReLU between them) acting on the normalised
state; it outputs k normalised actions. The normalisation statistics are buffers, so they are
stored in ``model.safetensors`` beside the weights, and every constructor argument is plain
JSON, stored in ``config.json`` by ``huggingface_hub``'s ``PyTorchModelHubMixin``:
``ChunkingPolicy.from_pretrained(dir_or_repo_id)`` rebuilds the same policy without unpickling
anything (only ``model.safetensors`` is ever read, with strict key checking).

Units: state = pose ``[x, y, z, roll, pitch, yaw]`` (m, rad); action = twist
``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import torch
from torch import nn

from fabco_policies.checkpoint import SafetensorsModelMixin, check_task_rate
from fabco_policies.ensembling import TemporalEnsembler
from fabco_policies.networks import five_layer_mlp


class ChunkingPolicy(
    nn.Module,
    SafetensorsModelMixin,
    library_name="fabco",
    tags=["fabco", "robotics", "imitation-learning", "action-chunking"],
):
    """Five-layer MLP mapping a state to a chunk of k actions, plus its run-time ensembler.

    Args:
        state_dim: size S of the state (6 for the pose).
        action_dim: size A of the action (6 for the twist).
        k: chunk length (the paper uses 8).
        hidden: width of the four hidden layers.
        newest_first: temporal-ensembling order; ``True`` gives the newest prediction of the
            current step the largest weight (see :mod:`fabco_policies.ensembling`).
        fps: control rate the policy was trained for (Hz).
        task: Gymnasium env id of the task, e.g. ``"fabco/PegInsertion-v0"`` (or ``None``).
        robot_limits: the robot limits the data came from, as a JSON-serialisable dict.
    """

    def __init__(
        self,
        state_dim: int = 6,
        action_dim: int = 6,
        k: int = 8,
        hidden: int = 256,
        newest_first: bool = True,
        fps: float = 20.0,
        task: str | None = None,
        robot_limits: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        for name, size in (
            ("state_dim", state_dim),
            ("action_dim", action_dim),
            ("k", k),
            ("hidden", hidden),
        ):
            if not isinstance(size, int) or isinstance(size, bool) or size < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {size!r}")
        if not isinstance(newest_first, bool):
            raise ValueError(f"newest_first must be true or false, got {newest_first!r}")
        fps = check_task_rate(task, fps)
        try:
            # The mixin silently drops a non-JSON argument from config.json; refuse it here.
            robot_limits = None if robot_limits is None else json.loads(json.dumps(robot_limits))
        except TypeError as err:
            raise TypeError(f"robot_limits must be JSON-serialisable: {err}") from err
        self.state_dim = state_dim
        self.action_dim = action_dim
        self.k = k
        self.hidden = hidden
        self.newest_first = newest_first
        self.fps = float(fps)
        self.task = task
        self.robot_limits = robot_limits

        self.net = five_layer_mlp(state_dim, k * action_dim, hidden)
        self._linears = [m for m in self.net if isinstance(m, nn.Linear)]

        self.register_buffer("state_mean", torch.zeros(state_dim))
        self.register_buffer("state_std", torch.ones(state_dim))
        self.register_buffer("action_mean", torch.zeros(action_dim))
        self.register_buffer("action_std", torch.ones(action_dim))

        self._ensembler = TemporalEnsembler(k, action_dim, newest_first=newest_first)

    def set_normalization(
        self,
        state_mean: np.ndarray,
        state_std: np.ndarray,
        action_mean: np.ndarray,
        action_std: np.ndarray,
    ) -> None:
        """Set the normalisation buffers: state (S,) in m/rad, action (A,) in m/s, rad/s.

        Standard deviations must be > 0 (the trainer floors them).
        """
        for name, value, dim in (
            ("state_mean", state_mean, self.state_dim),
            ("state_std", state_std, self.state_dim),
            ("action_mean", action_mean, self.action_dim),
            ("action_std", action_std, self.action_dim),
        ):
            arr = np.asarray(value, dtype=np.float32)
            if arr.shape != (dim,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be a finite array of shape ({dim},)")
            if name.endswith("std") and np.any(arr <= 0):
                raise ValueError(f"{name} must be > 0")
            getattr(self, name).copy_(torch.from_numpy(arr))

    def forward(self, state_norm: torch.Tensor) -> torch.Tensor:
        """Normalised state (..., S) -> normalised action chunk (..., k, A)."""
        out = self.net(state_norm)
        return out.unflatten(-1, (self.k, self.action_dim))

    def predict_chunk(self, state: np.ndarray) -> np.ndarray:
        """State (S,) or (N, S) in m/rad -> float32 chunk (k, A) or (N, k, A) in m/s, rad/s.

        Row i of a chunk is the action predicted for step t+i.
        """
        x = np.asarray(state, dtype=np.float32)
        if x.shape[-1:] != (self.state_dim,) or x.ndim > 2:
            raise ValueError(f"state must have shape ({self.state_dim},) or (N, {self.state_dim})")
        with torch.inference_mode():
            s = (torch.from_numpy(x) - self.state_mean) / self.state_std
            chunk = self.forward(s) * self.action_std + self.action_mean
        return chunk.numpy()

    def reset(self) -> None:
        """Forget earlier predictions; call at the start of every episode."""
        self._ensembler.reset()

    def select_action(self, state: np.ndarray) -> np.ndarray:
        """State (S,) in m/rad -> executed action (A,) in m/s, rad/s (temporal ensembling).

        Predicts a new chunk from ``state`` and returns the weighted mean of every prediction
        made so far for the current step (paper Eq. temporal_ensemble), as float64. One call
        per control step; call :meth:`reset` between episodes. Runs on the CPU under
        ``torch.inference_mode``; in a control loop, ``torch.set_num_threads(1)`` avoids
        thread hand-offs for these matrix-vector products.
        """
        x = np.asarray(state, dtype=np.float32)
        if x.shape != (self.state_dim,):
            raise ValueError(f"state must have shape ({self.state_dim},), got {x.shape}")
        with torch.inference_mode():
            # Same maths as forward(), unrolled into matrix-vector products for latency.
            h = torch.sub(torch.from_numpy(x), self.state_mean).div_(self.state_std)
            for layer in self._linears[:-1]:
                h = torch.addmv(layer.bias, layer.weight, h).relu_()
            last = self._linears[-1]
            chunk = torch.addmv(last.bias, last.weight, h).view(self.k, self.action_dim)
            chunk.mul_(self.action_std).add_(self.action_mean)
        return self._ensembler.update(chunk.numpy())
