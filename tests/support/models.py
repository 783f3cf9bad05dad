"""Small models with random weights, and what a local Hub served."""

from __future__ import annotations

import numpy as np
import torch

from fabco_dynamics.models import DynamicsModels
from fabco_envs import PEG_INSERTION_ID, RobotLimits
from fabco_policies.policy import ChunkingPolicy

from support.hub_server import HubServer


def make_policy(seed: int = 0) -> ChunkingPolicy:
    """A small policy with random weights and non-trivial normalisation."""
    torch.manual_seed(seed)
    policy = ChunkingPolicy(hidden=16, task=PEG_INSERTION_ID, robot_limits=RobotLimits().to_dict())
    rng = np.random.default_rng(seed)
    policy.set_normalization(
        rng.normal(size=6), rng.uniform(0.5, 2, 6), rng.normal(size=6), rng.uniform(0.5, 2, 6)
    )
    return policy.eval()


def make_dynamics(seed: int = 0) -> DynamicsModels:
    """Small dynamics models with random weights, normalisation and a calibrated sigma_f."""
    torch.manual_seed(seed)
    models = DynamicsModels(PEG_INSERTION_ID, idm_hidden=16, fdm_hidden=8)
    rng = np.random.default_rng(seed)
    models.set_normalization(
        {name: (rng.normal(size=6) * 0.01, rng.uniform(0.01, 0.1, 6)) for name in ("pose", "delta")}
        | {"action": (rng.normal(size=6) * 0.1, rng.uniform(0.1, 0.3, 6))}
    )
    models.sigma_f = rng.uniform(0.002, 0.02, 6)  # set after construction, as calibration does
    return models.eval()


def downloaded(hub: HubServer) -> set[str]:
    """Repo paths of the files the client fetched (HEAD or GET on ``resolve``)."""
    return {
        path.split("/resolve/", 1)[1].split("/", 1)[1]
        for _, path in hub.requests
        if "/resolve/" in path
    }


def constant_step_models(task: str, step: np.ndarray) -> DynamicsModels:
    """Models whose FDM predicts the same pose change ``step`` (6,) from every state and
    action, and whose IDM predicts zero: the last layers are zero, the output means are set."""
    models = DynamicsModels(task, idm_hidden=8, fdm_hidden=8)
    with torch.no_grad():
        models.fdm.weights[-1].zero_()
        models.fdm.biases[-1].zero_()
        last = [m for m in models.idm if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.zero_()
    models.set_normalization(
        {"delta": (np.asarray(step, dtype=float), np.ones(6)), "action": (np.zeros(6), np.ones(6))}
    )
    return models.eval()


def random_policy(task: str, seed: int = 0) -> ChunkingPolicy:
    torch.manual_seed(seed)
    return ChunkingPolicy(k=4, hidden=16, task=task).eval()
