"""The fully connected networks of FABCO: five linear layers with ReLU between them.

The networks are torch modules (trained and batch-evaluated in torch). For one input at a
time, where torch's per-call cost dominates, :func:`numpy_layers` takes a float32 snapshot of
a network's weights and :func:`numpy_forward` runs the same layers in numpy.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

Layers = list[tuple[np.ndarray, np.ndarray]]
"""A network's ``(weight, bias)`` per layer as numpy arrays: ``(in, out)`` and ``(out,)`` for a
:func:`five_layer_mlp`, ``(groups, in, out)`` and ``(groups, 1, out)`` for
:class:`IndependentMLPs`."""

NUM_LAYERS = 5
"""Fully connected layers in every FABCO network (the paper's IDM, FDM and policy)."""


def five_layer_mlp(in_dim: int, out_dim: int, hidden: int) -> nn.Sequential:
    """``Linear -> ReLU`` four times, then a linear output layer; hidden width ``hidden``."""
    widths = [in_dim] + [hidden] * (NUM_LAYERS - 1) + [out_dim]
    layers: list[nn.Module] = []
    for i in range(NUM_LAYERS):
        layers.append(nn.Linear(widths[i], widths[i + 1]))
        if i < NUM_LAYERS - 1:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class IndependentMLPs(nn.Module):
    """``groups`` independent five-layer MLPs evaluated together with batched matmuls.

    Each group has its own weights (nothing is shared); group ``g`` maps the common input
    (N, in_dim) to output (N, g). Mathematically the same as ``groups`` separate
    :func:`five_layer_mlp` networks with ``out_dim=1``, at a fraction of the Python cost.
    """

    def __init__(self, groups: int, in_dim: int, hidden: int) -> None:
        super().__init__()
        widths = [in_dim] + [hidden] * (NUM_LAYERS - 1) + [1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(widths[:-1], widths[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default initialisation
            self.weights.append(nn.Parameter(torch.empty(groups, fan_in, fan_out)))
            self.biases.append(nn.Parameter(torch.empty(groups, 1, fan_out)))
            nn.init.uniform_(self.weights[-1], -bound, bound)
            nn.init.uniform_(self.biases[-1], -bound, bound)
        self.groups = groups

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, in_dim) -> (N, groups)."""
        h = x.unsqueeze(0).expand(self.groups, *x.shape)
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(bias, h, weight)
            if i < last:
                h = torch.relu(h)
        return h.squeeze(-1).transpose(0, 1)


def numpy_layers(network: nn.Sequential | IndependentMLPs) -> Layers:
    """A float32 numpy copy of the weights of a :func:`five_layer_mlp` or an
    :class:`IndependentMLPs`, for :func:`numpy_forward` (later training does not change it)."""

    def array(t: torch.Tensor) -> np.ndarray:
        return t.detach().cpu().numpy().astype(np.float32, copy=True)

    if isinstance(network, IndependentMLPs):
        return [(array(w), array(b)) for w, b in zip(network.weights, network.biases, strict=True)]
    linears = [m for m in network if isinstance(m, nn.Linear)]
    return [(array(m.weight).T.copy(), array(m.bias)) for m in linears]


def numpy_forward(layers: Layers, x: np.ndarray) -> np.ndarray:
    """The network's forward pass in numpy, float32: (N, in_dim) -> (N, out_dim), or
    (N, groups) for :class:`IndependentMLPs` layers; ``Linear -> ReLU`` but for the last."""
    grouped = layers[0][0].ndim == 3
    h = x[None] if grouped else x
    last = len(layers) - 1
    for i, (weight, bias) in enumerate(layers):
        h = np.matmul(h, weight) + bias
        if i < last:
            np.maximum(h, 0.0, out=h)
    return h[..., 0].T if grouped else h
