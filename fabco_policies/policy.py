"""Action-chunking policy π(s_t) -> [a_t … a_{t+k-1}] with temporal ensembling at run time.

The network is five fully connected layers (ReLU between them) acting on the normalised
state; it outputs k normalised actions. The normalisation statistics are buffers, so they are
stored in ``model.safetensors`` beside the weights, and every constructor argument is plain
JSON, stored in ``config.json`` by ``huggingface_hub``'s ``PyTorchModelHubMixin``:
``ChunkingPolicy.from_pretrained(dir_or_repo_id)`` rebuilds the same policy without unpickling
anything (only ``model.safetensors`` is ever read, with strict key checking).

Units: state = pose ``[x, y, z, roll, pitch, yaw]`` (m, rad); action = twist
``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s).

Direction of travel (``history = h > 0``): the network also sees where the tool has been
heading over the last h control steps, ``u_t = d / max(|d|, v_0 h dt)`` with ``d`` the
position change ``x_t - x_{t-h}`` and ``v_0`` = :data:`DIRECTION_SPEED` (a unit vector when
moving, shrinking to 0 at rest; before an episode's first pose the robot is taken to be at
rest there). Demonstrations that pass the same pose in different directions (a circle traced
either way) give the pose alone two opposite actions, which a unimodal regressor blends; the
direction of travel tells them apart once the robot moves. It carries no speed on purpose:
given the recent velocity, a policy learns to copy it (a robot that slows down is taken to be
where the demonstrations stop), and the pose no longer sets where the motion ends.
``history = 0`` is the paper's input, the pose alone (this class's default, so policies saved
without a history load as they were); the trainer's default is three steps
(:data:`fabco_policies.training.HISTORY`; ``train.py policy --history 0`` for the
pose alone).
"""

from __future__ import annotations

import json
from collections import deque
from typing import Any

import numpy as np
import torch
from torch import nn

from fabco_dynamics.networks import five_layer_mlp
from fabco_envs.robot import robot_limits_from_file
from fabco_envs.tasks import TaskSpec, current_task_id, task_spec
from fabco_hub.checkpoint import (
    MAX_STEPS,
    MAX_WIDTH,
    SafetensorsModelMixin,
    check_size,
    check_task_rate,
)
from fabco_policies.ensembling import TemporalEnsembler

DIRECTION_SPEED = 0.02
"""Speed (m/s) below which the direction of travel shrinks towards 0 (the robot at rest)."""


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
        task: the task's spec, short name or Gymnasium env id (kept as ``task``, the env id,
            e.g. ``"fabco/PegInsertion-v0"``, and as ``spec``), or ``None``.
        robot_limits: the robot limits the data came from, as a JSON-serialisable dict.
        history: control steps over which the direction of travel is measured (module
            docstring); 0 = the pose alone. Needs 6-D poses.
    """

    def __init__(
        self,
        state_dim: int = 6,
        action_dim: int = 6,
        k: int = 8,
        hidden: int = 256,
        newest_first: bool = True,
        fps: float = 20.0,
        task: TaskSpec | str | None = None,
        robot_limits: dict[str, Any] | None = None,
        history: int = 0,
    ) -> None:
        super().__init__()
        for name, size, maximum in (
            ("state_dim", state_dim, MAX_WIDTH),
            ("action_dim", action_dim, MAX_WIDTH),
            ("k", k, MAX_STEPS),
            ("hidden", hidden, MAX_WIDTH),
        ):
            check_size(name, size, maximum)
        check_size("history", history, MAX_STEPS, minimum=0)
        if history and state_dim != 6:
            raise ValueError("a direction of travel (history > 0) needs 6-D pose states")
        if not isinstance(newest_first, bool):
            raise ValueError(f"newest_first must be true or false, got {newest_first!r}")
        task = current_task_id(task, stacklevel=3)
        spec = None if task is None else task_spec(task)
        fps = check_task_rate(spec, fps)
        try:
            # The mixin silently drops a non-JSON argument from config.json; refuse it here.
            robot_limits = None if robot_limits is None else json.loads(json.dumps(robot_limits))
        except TypeError as err:
            raise TypeError(f"robot_limits must be JSON-serialisable: {err}") from err
        if robot_limits is not None:
            robot_limits_from_file(robot_limits)
        self.state_dim = state_dim
        self.action_dim = action_dim
        self.k = k
        self.hidden = hidden
        self.newest_first = newest_first
        self.fps = float(fps)
        self.task = None if spec is None else spec.env_id
        self.spec = spec
        self.robot_limits = robot_limits
        self.history = history

        self.net = five_layer_mlp(state_dim + (3 if history else 0), k * action_dim, hidden)
        self._linears = [m for m in self.net if isinstance(m, nn.Linear)]

        self.register_buffer("state_mean", torch.zeros(state_dim))
        self.register_buffer("state_std", torch.ones(state_dim))
        self.register_buffer("action_mean", torch.zeros(action_dim))
        self.register_buffer("action_std", torch.ones(action_dim))

        self._past: deque[np.ndarray] = deque(maxlen=history + 1)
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
        """Normalised input (..., S [+ 3]) -> normalised action chunk (..., k, A).

        The input is :func:`window_features` normalised by :meth:`normalize_features`
        (for h = 0: the normalised state).
        """
        out = self.net(state_norm)
        return out.unflatten(-1, (self.k, self.action_dim))

    def normalize_features(self, features: torch.Tensor) -> torch.Tensor:
        """Features (..., S [+ 3]) of :func:`window_features` -> the network's input (the pose
        normalised, the direction of travel as it is)."""
        pose = (features[..., : self.state_dim] - self.state_mean) / self.state_std
        return torch.cat([pose, features[..., self.state_dim :]], dim=-1)

    def predict_chunk(self, state: np.ndarray, past: np.ndarray | None = None) -> np.ndarray:
        """State (S,) or (N, S) in m/rad -> float32 chunk (k, A) or (N, k, A) in m/s, rad/s.

        Row i of a chunk is the action predicted for step t+i. With a history, ``past``
        holds the h poses before each state, oldest first ((h, S) or (N, h, S)); None
        means at rest (the state repeated).
        """
        x = np.asarray(state, dtype=np.float32)
        if x.shape[-1:] != (self.state_dim,) or x.ndim > 2:
            raise ValueError(f"state must have shape ({self.state_dim},) or (N, {self.state_dim})")
        if past is None:
            window = np.repeat(x[..., None, :], self.history + 1, axis=-2)
        else:
            past = np.asarray(past, dtype=np.float32)
            if past.shape != (*x.shape[:-1], self.history, self.state_dim):
                raise ValueError(
                    f"past must have shape {(*x.shape[:-1], self.history, self.state_dim)}"
                )
            window = np.concatenate([past, x[..., None, :]], axis=-2)
        with torch.inference_mode():
            s = self.normalize_features(torch.from_numpy(window_features(window, self.fps)))
            chunk = self.forward(s) * self.action_std + self.action_mean
        return chunk.numpy()

    def reset(self) -> None:
        """Forget earlier predictions and poses; call at the start of every episode."""
        self._ensembler.reset()
        self._past.clear()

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
        if self.history:
            if not self._past:
                self._past.extend([x] * self.history)
            self._past.append(x)
            x = window_features(np.stack(self._past), self.fps)
        with torch.inference_mode():
            # Same maths as forward(), unrolled into matrix-vector products for latency.
            if self.history:
                h = self.normalize_features(torch.from_numpy(x))
            else:
                h = torch.sub(torch.from_numpy(x), self.state_mean).div_(self.state_std)
            for layer in self._linears[:-1]:
                h = torch.addmv(layer.bias, layer.weight, h).relu_()
            last = self._linears[-1]
            chunk = torch.addmv(last.bias, last.weight, h).view(self.k, self.action_dim)
            chunk.mul_(self.action_std).add_(self.action_mean)
        return self._ensembler.update(chunk.numpy())


def window_features(window: np.ndarray, fps: float) -> np.ndarray:
    """Poses ``p_{t-h} … p_t`` (..., h+1, 6), oldest first, at ``fps`` Hz -> the policy's
    features, float32: the pose ``p_t`` (..., 6) for h = 0, else ``[p_t, u_t]`` (..., 9) with
    ``u_t`` the direction of travel (module docstring)."""
    window = np.asarray(window, dtype=np.float32)
    current = window[..., -1, :]
    history = window.shape[-2] - 1
    if not history:
        return current
    d = current[..., :3] - window[..., 0, :3]
    scale = np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), DIRECTION_SPEED * history / fps)
    return np.concatenate([current, d / scale], axis=-1).astype(np.float32)


def history_features(states: np.ndarray, history: int, fps: float) -> np.ndarray:
    """An episode's poses (T, S) -> the policy's features at every step (T, S [+ 3]), the
    robot at rest at the first pose before the episode (:func:`window_features`)."""
    states = np.asarray(states, dtype=np.float32)
    padded = np.concatenate([np.repeat(states[:1], history, axis=0), states])
    index = np.arange(len(states))[:, None] + np.arange(history + 1)
    return window_features(padded[index], fps)
