"""Training the dynamics models on robot data, and calibrating sigma_f.

Robot episodes are split by episode into training, calibration and test sets. The IDM and
the six FDMs are trained together (one optimiser, the sum of their L1 losses on normalised
targets; their parameters are disjoint, so they learn independently). sigma_f is then
calibrated on the calibration episodes (:func:`calibrate`): the smallest per-component scales
under which held-out feasible motion keeps a median f_t of 0.94 and at most 5 % of steps
below 0.75 (``docs/estimator.md``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from fabco_envs.robot import RobotLimits
from fabco_policies.dynamics import DynamicsModels
from fabco_policies.feasibility import calibrate_sigma_f, pose_difference

CALIBRATION_MEDIAN = 0.94
"""Calibration target: feasible held-out motion has at least this median f_t ..."""
CALIBRATION_LOW_QUANTILE = (0.05, 0.75)
"""... and at most 5 % of its steps score below 0.75 (weight 1 needs f_t >= kappa = 0.7)."""


@dataclass(frozen=True)
class RobotEpisode:
    """Robot data of one episode: poses (T, 6) in m/rad, commanded actions (T, 6) in m/s, rad/s.

    ``poses[t + 1]`` is the result of ``actions[t]``.
    """

    poses: np.ndarray
    actions: np.ndarray


@dataclass
class Split:
    """Episode indices of the training, calibration and test sets."""

    train: list[int]
    calibration: list[int]
    test: list[int]


@dataclass
class TrainingResult:
    """The trained models, the split, per-epoch losses and timings."""

    models: DynamicsModels
    split: Split
    history: dict[str, Any] = field(default_factory=dict)


def split_episodes(n: int, seed: int, fractions: tuple[float, float] = (0.1, 0.1)) -> Split:
    """Shuffle ``n`` episode indices; ``fractions`` of them (at least 1 each) for calibration
    and test."""
    if n < 3:
        raise ValueError(f"need at least 3 robot episodes (train/calibration/test), got {n}")
    order = np.random.default_rng(seed).permutation(n).tolist()
    n_cal = max(1, round(fractions[0] * n))
    n_test = max(1, round(fractions[1] * n))
    return Split(order[n_cal + n_test :], order[:n_cal], order[n_cal : n_cal + n_test])


def transitions(episodes: Sequence[RobotEpisode]) -> dict[str, np.ndarray]:
    """Stack the transitions of episodes: ``prev``, ``pose``, ``next``, ``action`` (N, 6).

    Each episode contributes its steps 0..T-2 with ``p_{-1} = p_0`` (the robot starts at rest).
    """
    parts: dict[str, list[np.ndarray]] = {"prev": [], "pose": [], "next": [], "action": []}
    for episode in episodes:
        poses = np.asarray(episode.poses, dtype=float)
        if len(poses) < 2:
            continue
        parts["prev"].append(np.vstack([poses[:1], poses[:-2]]))
        parts["pose"].append(poses[:-1])
        parts["next"].append(poses[1:])
        parts["action"].append(np.asarray(episode.actions, dtype=float)[:-1])
    if not parts["pose"]:
        raise ValueError("no robot transitions: every episode is shorter than 2 frames")
    return {key: np.concatenate(value) for key, value in parts.items()}


def _stats(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return x.mean(axis=0), x.std(axis=0)


def train_dynamics(
    episodes: Sequence[RobotEpisode],
    task: str,
    fps: float = 20.0,
    robot_limits: RobotLimits | None = None,
    *,
    epochs: int = 60,
    batch_size: int = 512,
    lr: float = 2e-3,
    idm_hidden: int = 128,
    fdm_hidden: int = 64,
    fdm_velocity: bool = True,
    seed: int = 0,
    progress: bool = True,
) -> TrainingResult:
    """Train IDM + FDM on robot episodes and calibrate sigma_f on held-out episodes.

    The operating box is the bounding box of the training positions. Returns the models
    (estimator ``"fabco"``, calibrated sigma_f), the episode split and a
    history with per-epoch training losses (``idm_loss``, ``fdm_loss``) and ``train_time_s``.
    Seeded: same data and seed, same models.
    """
    if epochs < 1 or batch_size < 1 or not lr > 0:
        raise ValueError("epochs and batch_size must be >= 1 and lr > 0")
    limits = robot_limits if robot_limits is not None else RobotLimits()
    split = split_episodes(len(episodes), seed)
    data = transitions([episodes[i] for i in split.train])
    delta_prev = pose_difference(data["pose"], data["prev"])
    delta_next = pose_difference(data["next"], data["pose"])

    positions = np.vstack([data["pose"][:, :3], data["next"][:, :3]])
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        models = DynamicsModels(
            task,
            fps,
            limits.to_dict(),
            idm_hidden=idm_hidden,
            fdm_hidden=fdm_hidden,
            fdm_velocity=fdm_velocity,
            operating_box=[positions.min(axis=0).tolist(), positions.max(axis=0).tolist()],
        )
    models.set_normalization(
        {
            "pose": _stats(data["pose"]),
            "delta": _stats(np.vstack([delta_prev, delta_next])),
            "action": _stats(data["action"]),
        }
    )
    tensors = {
        "pose": data["pose"],
        "delta_prev": delta_prev,
        "delta_next": delta_next,
        "action": data["action"],
    }
    tensors = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in tensors.items()}
    action_target = models._norm("action", tensors["action"])
    delta_target = models._norm("delta", tensors["delta_next"])

    optimizer = torch.optim.Adam(models.parameters(), lr=lr)
    steps_per_epoch = int(np.ceil(len(action_target) / batch_size))
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, epochs * steps_per_epoch)
    generator = torch.Generator().manual_seed(seed)
    history: dict[str, Any] = {"idm_loss": [], "fdm_loss": []}
    start = time.perf_counter()
    models.train()
    bar = tqdm(range(epochs), desc="dynamics", disable=not progress, unit="epoch")
    for _ in bar:
        order = torch.randperm(len(action_target), generator=generator)
        idm_total = fdm_total = 0.0
        for begin in range(0, len(order), batch_size):
            idx = order[begin : begin + batch_size]
            idm_out = models.idm_normalized(
                tensors["pose"][idx], tensors["delta_prev"][idx], tensors["delta_next"][idx]
            )
            fdm_out = models.fdm_normalized(
                tensors["pose"][idx], tensors["delta_prev"][idx], tensors["action"][idx]
            )
            idm_loss = (idm_out - action_target[idx]).abs().mean()
            fdm_loss = (fdm_out - delta_target[idx]).abs().mean()
            optimizer.zero_grad()
            (idm_loss + fdm_loss).backward()
            optimizer.step()
            scheduler.step()
            idm_total += idm_loss.item() * len(idx)
            fdm_total += fdm_loss.item() * len(idx)
        history["idm_loss"].append(idm_total / len(order))
        history["fdm_loss"].append(fdm_total / len(order))
        bar.set_postfix(idm=f"{history['idm_loss'][-1]:.4f}", fdm=f"{history['fdm_loss'][-1]:.4f}")
    models.eval()
    history["train_time_s"] = time.perf_counter() - start
    history["train_transitions"] = len(action_target)

    calibrate(models, [episodes[i] for i in split.calibration])
    return TrainingResult(models, split, history)


def calibrate(models: DynamicsModels, episodes: Sequence[RobotEpisode]) -> np.ndarray:
    """Set ``models.sigma_f`` from feasible robot episodes never used in training.

    The shape across components is each component's 90th-percentile error
    (:func:`fabco_policies.feasibility.calibrate_sigma_f`); one common factor then scales all
    components to the smallest sigma_f (the most sensitive estimator) under which these
    episodes have a median f_t of :data:`CALIBRATION_MEDIAN` and at most 5 % of steps below
    0.75. With the minimum over components, ``f_t = exp(-max_d e_d / sigma_d)`` (the reach
    term is 0 on the robot's own motion), so the factor is solved for directly.
    Returns the new sigma_f (6,).
    """
    errors = np.vstack([models.errors(e.poses) for e in episodes])
    shape = calibrate_sigma_f(errors)
    worst = (errors / shape).max(axis=1)
    quantile, floor = CALIBRATION_LOW_QUANTILE
    scale = max(
        np.median(worst) / -np.log(CALIBRATION_MEDIAN),
        np.quantile(worst, 1.0 - quantile) / -np.log(floor),
    )
    models.sigma_f = shape * scale
    return models.sigma_f


def paper_sigma_f(models: DynamicsModels, episodes: Sequence[RobotEpisode]) -> float:
    """A single sigma_f for the paper's estimator, calibrated like the per-component one.

    Pools the per-component errors of the paper estimator (no prior) on ``episodes``: the
    pooled 90th-percentile error scores 0.9. Metres and radians are pooled as the paper's
    single sigma_f does.
    """
    paper = models.with_estimator("paper", 1.0)
    errors = np.concatenate([paper.errors(e.poses).ravel() for e in episodes])
    return float(calibrate_sigma_f(np.tile(errors[:, None], (1, 6)))[0])
