"""Training the dynamics models on robot data, and calibrating sigma_f.

Robot episodes are split by episode into training, calibration and test sets. The IDM and
the six FDMs are trained together (one optimiser, the sum of their L1 losses on normalised
targets; their parameters are disjoint, so they learn independently). sigma_f is then
calibrated on the calibration episodes (:func:`calibrate`): the smallest per-component scales
under which held-out feasible motion, with each level of position noise a pose source may
have, keeps a median f_t of 0.94 and at most 5 % of steps below 0.75 (``docs/estimator.md``).

The action labels a demonstration gets are the IDM's outputs, so the defaults here are the
ones measured to label held-out feasible motion without drift (``docs/labels.md``): the
``"motion"`` input (no position, :data:`DEFAULT_IDM_PAST` past steps), the ``"executed"``
target, and :data:`DEFAULT_POSE_NOISE` of motion-capture-like noise on the IDM's input
poses during training. sigma_f is calibrated for a range of such noise
(:data:`CALIBRATION_NOISE_LEVELS`); the pose source's noise picks the level when scoring.
``idm_input="paper", idm_target="commanded", pose_noise=0`` is the paper's IDM.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from fabco_dynamics.models import DynamicsModels
from fabco_envs.robot import RobotLimits
from fabco_envs.robot_episodes import RobotEpisode, executed_twists
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_feasibility.scores import calibrate_sigma_f, pose_difference

CALIBRATION_MEDIAN = 0.94
"""Calibration target: feasible held-out motion has at least this median f_t ..."""
CALIBRATION_LOW_QUANTILE = (0.05, 0.75)
"""... and at most 5 % of its steps score below 0.75 (weight 1 needs f_t >= kappa = 0.7)."""
CALIBRATION_NOISE_LEVELS = (0.0, 0.0001, 0.0002, 0.0003, 0.0005, 0.001, 0.002)
"""Position noise levels (std, m) sigma_f is calibrated for: exact poses, the sub-millimetre
noise of optical motion capture and hand tremor, and up to 2 mm for coarser trackers."""
DEFAULT_IDM_INPUT = "motion"
DEFAULT_IDM_PAST = 3
DEFAULT_IDM_TARGET = "executed"
DEFAULT_POSE_NOISE = 0.0003
"""Std (m) of the white noise added to the IDM's input positions while training (the
targets stay the robot's): demonstrations come from motion capture, robot data do not."""


def _model_default(name: str) -> Any:
    """The default of a :class:`DynamicsModels` constructor argument (its one definition)."""
    return inspect.signature(DynamicsModels).parameters[name].default


@dataclass(frozen=True)
class DynamicsTrainingConfig:
    """How the dynamics models are trained: the one home of these defaults
    (:func:`train_dynamics`, ``train_dynamics_models``, ``train.py dynamics`` and the study
    read them from here; the network sizes are :class:`DynamicsModels`' own)."""

    epochs: int = field(default=100, metadata={"help": "training epochs"})
    batch_size: int = field(default=512, metadata={"help": "transitions per Adam step"})
    lr: float = field(default=2e-3, metadata={"help": "initial (cosine-decayed) learning rate"})
    idm_hidden: int = field(
        default=_model_default("idm_hidden"), metadata={"help": "IDM hidden width"}
    )
    fdm_hidden: int = field(
        default=_model_default("fdm_hidden"), metadata={"help": "hidden width of each FDM"}
    )
    fdm_velocity: bool = field(
        default=_model_default("fdm_velocity"),
        metadata={"help": "the FDMs also see the previous step's pose change"},
    )
    idm_input: str = field(
        default=DEFAULT_IDM_INPUT,
        metadata={"help": "what the IDM sees: motion (default), delta or paper"},
    )
    idm_past: int = field(
        default=DEFAULT_IDM_PAST, metadata={"help": "past pose steps the IDM sees"}
    )
    idm_target: str = field(
        default=DEFAULT_IDM_TARGET,
        metadata={"help": "the IDM's target: the executed (default) or the commanded twist"},
    )
    pose_noise: float = field(
        default=DEFAULT_POSE_NOISE,
        metadata={"help": "std (m) of the noise on the IDM's input positions in training"},
    )
    seed: int = field(default=0, metadata={"help": "seeds the split and the training"})
    threads: int = field(
        default=1,
        metadata={"help": "torch intra-op threads while training (restored afterwards)"},
    )


@contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """Run the block with ``threads`` torch intra-op threads, then restore the former number.

    The dynamics networks are small (batches of 512 through 64-128-wide MLPs), so a second
    thread has little to share, and on a loaded machine torch's OpenMP threads wait for each
    other, so an epoch on one thread is much faster than on torch's default.
    """
    if int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        yield
    finally:
        torch.set_num_threads(before)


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


def transitions(
    episodes: Sequence[RobotEpisode],
    past: int = 1,
    target: str = "commanded",
    limits: RobotLimits | None = None,
    dt: float = 0.05,
) -> dict[str, np.ndarray]:
    """Stack the transitions of episodes: ``prev``, ``pose``, ``next``, ``action`` (N, 6) and
    ``window`` (N, past + 2, 6), the poses ``p_{t-past} .. p_{t+1}``.

    Each episode contributes its steps 0..T-2 with ``p_{-i} = p_0`` (the robot starts at
    rest). ``action`` is the ``"commanded"`` or the ``"executed"`` twist (the latter from the
    episode, or from the commanded one with ``limits`` and ``dt``).
    """
    parts: dict[str, list[np.ndarray]] = {
        "prev": [], "pose": [], "next": [], "action": [], "window": []
    }  # fmt: skip
    for episode in episodes:
        poses = np.asarray(episode.poses, dtype=float)
        if len(poses) < 2:
            continue
        padded = np.vstack([np.repeat(poses[:1], past, axis=0), poses])
        n = len(poses) - 1
        parts["window"].append(np.stack([padded[i : i + n] for i in range(past + 2)], axis=1))
        parts["prev"].append(np.vstack([poses[:1], poses[:-2]]))
        parts["pose"].append(poses[:-1])
        parts["next"].append(poses[1:])
        if target == "commanded":
            actions = episode.actions
        elif episode.executed is not None:
            actions = episode.executed
        else:
            actions = executed_twists(episode.actions, limits or RobotLimits(), dt)
        parts["action"].append(np.asarray(actions, dtype=float)[:-1])
    if not parts["pose"]:
        raise ValueError("no robot transitions: every episode is shorter than 2 frames")
    return {key: np.concatenate(value) for key, value in parts.items()}


def _stats(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return x.mean(axis=0), x.std(axis=0)


def train_dynamics(
    episodes: Sequence[RobotEpisode],
    task: TaskSpec | str,
    fps: float = 20.0,
    robot_limits: RobotLimits | None = None,
    *,
    epochs: int = DynamicsTrainingConfig.epochs,
    batch_size: int = DynamicsTrainingConfig.batch_size,
    lr: float = DynamicsTrainingConfig.lr,
    idm_hidden: int = DynamicsTrainingConfig.idm_hidden,
    fdm_hidden: int = DynamicsTrainingConfig.fdm_hidden,
    fdm_velocity: bool = DynamicsTrainingConfig.fdm_velocity,
    idm_input: str = DynamicsTrainingConfig.idm_input,
    idm_past: int = DynamicsTrainingConfig.idm_past,
    idm_target: str = DynamicsTrainingConfig.idm_target,
    pose_noise: float = DynamicsTrainingConfig.pose_noise,
    seed: int = DynamicsTrainingConfig.seed,
    threads: int = DynamicsTrainingConfig.threads,
    progress: bool = True,
) -> TrainingResult:
    """Train IDM + FDM on robot episodes and calibrate sigma_f on held-out episodes.

    ``idm_input``, ``idm_past``, ``idm_target``: the IDM's parametrisation
    (:class:`DynamicsModels`; ``idm_past`` applies to ``"motion"`` only); ``pose_noise``: std
    (m) of the noise on the IDM's input positions during training (module docstring);
    ``threads``: torch intra-op threads while training (:func:`torch_threads`).

    The operating box is the bounding box of the training positions. Returns the models
    (the task's estimator, :attr:`fabco_envs.tasks.TaskSpec.estimator`; calibrated sigma_f),
    the episode split and a history with per-epoch training losses (``idm_loss``,
    ``fdm_loss``) and ``train_time_s``.
    Seeded: same data and seed, same models. Defaults: :class:`DynamicsTrainingConfig`.
    """
    if epochs < 1 or batch_size < 1 or not lr > 0:
        raise ValueError("epochs and batch_size must be >= 1 and lr > 0")
    spec = task_spec(task)
    limits = robot_limits if robot_limits is not None else RobotLimits()
    if not pose_noise >= 0:
        raise ValueError(f"pose_noise must be >= 0, got {pose_noise!r}")
    idm_past = idm_past if idm_input == "motion" else 1
    split = split_episodes(len(episodes), seed)
    data = transitions([episodes[i] for i in split.train], idm_past, idm_target, limits, 1.0 / fps)
    delta_prev = pose_difference(data["pose"], data["prev"])
    delta_next = pose_difference(data["next"], data["pose"])

    positions = np.vstack([data["pose"][:, :3], data["next"][:, :3]])
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        models = DynamicsModels(
            spec,
            fps,
            limits.to_dict(),
            idm_hidden=idm_hidden,
            fdm_hidden=fdm_hidden,
            fdm_velocity=fdm_velocity,
            idm_input=idm_input,
            idm_past=idm_past,
            idm_target=idm_target,
            estimator=spec.estimator,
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
        "window": data["window"],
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
    with torch_threads(threads):
        for _ in bar:
            order = torch.randperm(len(action_target), generator=generator)
            idm_total = fdm_total = 0.0
            for begin in range(0, len(order), batch_size):
                idx = order[begin : begin + batch_size]
                window = tensors["window"][idx]
                if pose_noise > 0:
                    noise = torch.randn(window.shape[:2] + (3,), generator=generator) * pose_noise
                    window = torch.cat([window[..., :3] + noise, window[..., 3:]], dim=-1)
                idm_out = models.idm_normalized(window)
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
            bar.set_postfix(
                idm=f"{history['idm_loss'][-1]:.4f}", fdm=f"{history['fdm_loss'][-1]:.4f}"
            )
    models.eval()
    history["train_time_s"] = time.perf_counter() - start
    history["train_transitions"] = len(action_target)

    calibrate(models, [episodes[i] for i in split.calibration], seed)
    return TrainingResult(models, split, history)


def calibrate(
    models: DynamicsModels, episodes: Sequence[RobotEpisode], seed: int = 0
) -> np.ndarray:
    """Set ``models.sigma_f_by_noise`` and ``models.sigma_f`` (at ``models.pose_noise``) from
    feasible robot episodes never used in training.

    Demonstrations reach the estimator through a pose source with its own position noise
    (motion capture, a hand's tremor), the robot episodes do not; so sigma_f is calibrated
    once per level of :data:`CALIBRATION_NOISE_LEVELS`, on the episodes with white noise of
    that std (m) on their positions (seeded by ``seed``), and
    :meth:`DynamicsModels.at_pose_noise` picks the source's level when scoring.

    Per level (:func:`sigma_f_for`): the shape across components is each component's
    90th-percentile error (:func:`fabco_feasibility.scores.calibrate_sigma_f`); one common
    factor then scales all components to the smallest sigma_f (the most sensitive estimator)
    under which these episodes have a median f_t of :data:`CALIBRATION_MEDIAN` and at most 5 %
    of steps below 0.75. With the minimum over components, ``f_t = exp(-max_d e_d / sigma_d)``
    (the models' error alone: the prior terms are design constants, not calibrated), so the
    factor is solved for directly. Returns the new sigma_f (6,).
    """
    table = [
        sigma_f_for(models, noisy_poses([e.poses for e in episodes], level, seed))
        for level in CALIBRATION_NOISE_LEVELS
    ]
    models.sigma_f_by_noise = {
        "pose_noise": list(CALIBRATION_NOISE_LEVELS),
        "sigma_f": [sigma.tolist() for sigma in table],
    }
    models.sigma_f = models.at_pose_noise(models.pose_noise).sigma_f
    return models.sigma_f


def sigma_f_for(models: DynamicsModels, poses: Sequence[np.ndarray]) -> np.ndarray:
    """The calibrated sigma_f (6,) for feasible pose sequences (T_i, 6) (:func:`calibrate`)."""
    errors = np.vstack([models.errors(p) for p in poses])
    shape = calibrate_sigma_f(errors)
    worst = (errors / shape).max(axis=1)
    quantile, floor = CALIBRATION_LOW_QUANTILE
    scale = max(
        np.median(worst) / -np.log(CALIBRATION_MEDIAN),
        np.quantile(worst, 1.0 - quantile) / -np.log(floor),
    )
    return shape * scale


def paper_sigma_f(
    models: DynamicsModels,
    episodes: Sequence[RobotEpisode],
    pose_noise: float = 0.0,
    seed: int = 0,
) -> float:
    """A single sigma_f for the paper's estimator, calibrated like the per-component one on
    ``episodes`` with white noise of std ``pose_noise`` (m) on their positions (seeded by
    ``seed``, :func:`noisy_poses`).

    Pools the per-component errors of the paper estimator (no prior) on ``episodes``: the
    pooled 90th-percentile error scores 0.9. Metres and radians are pooled as the paper's
    single sigma_f does.
    """
    paper = models.with_estimator("paper", 1.0)
    poses = noisy_poses([e.poses for e in episodes], pose_noise, seed)
    errors = np.concatenate([paper.errors(p).ravel() for p in poses])
    return float(calibrate_sigma_f(np.tile(errors[:, None], (1, 6)))[0])


def noisy_poses(
    sequences: Sequence[np.ndarray], pose_noise: float, seed: int = 0
) -> list[np.ndarray]:
    """Pose sequences (T_i, 6) with white noise of std ``pose_noise`` (m) on the positions,
    as motion capture adds it, drawn in order from ``default_rng(seed)``; copies of the poses
    themselves when ``pose_noise`` is 0."""
    rng = np.random.default_rng(seed)
    noisy = []
    for sequence in sequences:
        poses = np.array(sequence, dtype=float)
        if pose_noise > 0:
            poses[:, :3] += rng.normal(0.0, pose_noise, poses[:, :3].shape)
        noisy.append(poses)
    return noisy
