"""Feasibility-aware policy learning (FPL): chunked, weighted L1 behaviour cloning.

Paper Eq. (policy1): J = Σ_t ‖w_t ⊙ (ã_t^ch − π(s_t))‖₁ with ã_t^ch = [ã_t … ã_{t+k-1}] the IDM
actions of the next k steps and w_t = [w_t … w_{t+k-1}] their training weights
(:func:`fabco_feasibility.scores.training_weights`). Chunk steps past the end of an episode
are masked out (weight 0), never padded with made-up actions, so every step t of an episode is
a training input (the paper sums t = 1 … T−k only). The BCO baseline (``fpl=False``) is the
same trainer with every weight 1.

Units: states (poses) in m/rad, actions (twists) in m/s, rad/s. The loss is computed on
normalised actions (``(a − mean) / std`` per component, statistics from the training data,
std floored in physical units so that a component the demonstrations keep constant — e.g.
the peg's orientation — does not turn the robot's millimetre-scale deviations into many
standard deviations).

Corrective augmentation (``corrective_noise``): a policy that only ever sees demonstrated
states has never seen how to come back from a deviation, and its errors compound (the peg
ends beside the vial). Because the state is the pose and the action its velocity, a
deviation ``d`` has a known correction: half of the training inputs are perturbed,
``s + d`` with ``d ~ N(0, sigma)``, and their target chunk gets ``-gain * d`` added (a pose
error corrected at ``gain`` per second), in the spirit of DART's noise injection. With an
direction of travel (``history``) the whole window of past poses is offset by the same
``d``: the robot beside the demonstration, heading as it did.

Label lead (``label_lead``): the IDM's labels follow the demonstrated motion and trail the
commands that reproduce it by about the robot's command lag (``docs/labels.md``); the
trainer turns them into commands with the lag's inverse
(:func:`fabco_feasibility.robot_prior.lag_lead`) before chunking. Labels that already are
commands (e.g. :func:`fabco_feasibility.robot_prior.lag_inverted_twist`) take ``label_lead=0``.

Label source (``labels``): ``"idm"`` learns the dataset's actions, the IDM's labels (the
paper's). ``"commands"`` (the default) learns, without a learned model, the commands that
make the robot trace each demonstrated path at the speed it can reach
(:func:`fabco_feasibility.robot_prior.demonstration_commands`: the positions smoothed, the path
retimed so that no step is faster than the speed limits, the robot's lag inverted); the
states are the smoothed, retimed poses and each keeps the weight of the demonstrated step it comes
from. A feasible demonstration is not retimed; a too-fast one keeps its path
(``docs/labels.md``).

"""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from tqdm.auto import tqdm

from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_feasibility.robot_prior import demonstration_commands, lag_lead, response_time_constant
from fabco_policies.fpl_loss import corrective_perturbation, weighted_chunk_l1
from fabco_policies.policy import ChunkingPolicy, history_features

STD_FLOOR = 1e-3
"""Smallest normalisation std of components without a physical floor below."""
POSE_STD_FLOOR = np.array([0.005] * 3 + [0.05] * 3, dtype=np.float32)
"""Smallest std of pose states (m, rad) and twist actions (m/s, rad/s)."""
CORRECTIVE_NOISE = (0.005, 0.02)
"""Default std of the corrective augmentation's pose perturbations (m, rad)."""
CORRECTION_GAIN = 2.0
"""Default correction of the augmentation (1/s): velocity per unit pose error."""
DIRECTION_NOISE = 0.3
"""Default std of the noise on the direction of travel's components (a unit vector)."""
DIRECTION_HISTORY = 3
"""The direction-of-travel window over three steps (the default, :data:`HISTORY`)."""
HISTORY = DIRECTION_HISTORY
"""Default direction-of-travel window of a trained policy (control steps; 0: the pose alone,
the paper's input). The direction of travel tells apart demonstrations that pass the same
pose both ways; it goes with the default ``labels="commands"`` (``benchmarks/labels.py``
measures both on the demonstration families and the sanity check, ``docs/labels.md``)."""
LABEL_SOURCES = ("idm", "commands")
"""What a policy learns (``labels``): the dataset's IDM actions, or the commands that trace
each demonstration's path at the speed the robot reaches (module docstring)."""


def _task_response_time_constant(spec: TaskSpec | None, limits: RobotLimits) -> float:
    """The time constant (s) of the robot's response from command to motion: the task's
    (:attr:`fabco_envs.tasks.TaskSpec.response_time_constant`; the arm has no command lag),
    else the v0 robot's for ``limits``
    (:func:`fabco_feasibility.robot_prior.response_time_constant`)."""
    own = None if spec is None else spec.response_time_constant
    return response_time_constant(limits) if own is None else own


def command_labels(
    states: np.ndarray,
    weights: np.ndarray,
    task: TaskSpec | None,
    limits: RobotLimits,
    fps: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What the trainer learns by default from one demonstration (``labels="commands"``).

    ``states`` (T, 6) are its poses (m, rad) at ``fps`` Hz and ``weights`` (T,) its training
    weights. Returns the retimed poses (T', 6) the policy learns on, the commands (T', 6,
    float32; m/s, rad/s) that trace them
    (:func:`fabco_feasibility.robot_prior.demonstration_commands` with the task's response
    time constant), each retimed pose's weight (T',), that of the demonstrated step it comes
    from, and its fractional index into the demonstration (T',).
    """
    response = _task_response_time_constant(task, limits)
    states, actions, source = demonstration_commands(states, limits, 1.0 / fps, response)
    weights = np.asarray(weights)[np.minimum(source.astype(int), len(weights) - 1)]
    return states, actions.astype(np.float32), weights, source


def _policy_default(name: str) -> Any:
    """The default of a :class:`ChunkingPolicy` constructor argument (its one definition)."""
    return inspect.signature(ChunkingPolicy).parameters[name].default


class NoFeasibleStepsError(ValueError):
    """Feasibility-aware policy learning has nothing to learn from: every training weight of
    the selected demonstrations is zero (a result of the data, not a bug)."""


@dataclass(frozen=True)
class PolicyTrainingConfig:
    """How a policy is trained: the one home of these defaults (:func:`train_policy`,
    ``train_policy_from_dataset``, ``train.py policy`` read them from here; the network's
    are :class:`ChunkingPolicy`'s own)."""

    k: int = field(
        default=_policy_default("k"), metadata={"help": "chunk length (actions per prediction)"}
    )
    fpl: bool = field(
        default=True,
        metadata={"help": "feasibility-aware policy learning (--no-fpl: every weight 1, BCO)"},
    )
    epochs: int = field(default=150, metadata={"help": "training epochs"})
    batch_size: int = field(default=256, metadata={"help": "training inputs per Adam step"})
    lr: float = field(default=1e-3, metadata={"help": "initial (cosine-decayed) learning rate"})
    hidden: int = field(
        default=_policy_default("hidden"), metadata={"help": "width of the hidden layers"}
    )
    newest_first: bool = field(
        default=_policy_default("newest_first"),
        metadata={"help": "temporal ensembling weighs the newest prediction most"},
    )
    seed: int = field(default=0, metadata={"help": "seeds the weights and the batch order"})
    corrective_noise: tuple[float, float] | None = field(
        default=CORRECTIVE_NOISE,
        metadata={"help": "std (m, rad) of the corrective augmentation's pose perturbations"},
    )
    correction_gain: float = field(
        default=CORRECTION_GAIN, metadata={"help": "the augmentation's correction (1/s)"}
    )
    direction_noise: float = field(
        default=DIRECTION_NOISE,
        metadata={"help": "std of the noise on the direction of travel while training"},
    )
    history: int = field(
        default=HISTORY,
        metadata={
            "help": "steps over which the policy sees the direction of travel (0: pose only)",
            "minimum": 0,
        },
    )
    labels: str = field(
        default="commands",
        metadata={
            "help": "the actions learnt: 'idm' (the dataset's action column) or 'commands' "
            "(the commands that trace each demonstrated path at the speed the robot reaches, "
            "from its poses and the robot's lag; no learned model)",
            "choices": LABEL_SOURCES,
        },
    )
    label_lead: float | None = field(
        default=0.0,
        metadata={
            "help": "time constant (s) of the lag inverted on the labels (0: labels used as "
            "they are; None in Python: the robot's response time constant, for v0 its "
            "command lag + servo time constant)"
        },
    )


def make_chunks(
    states: np.ndarray, actions: np.ndarray, weights: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Build the chunked training set of one episode.

    Args:
        states: (T, S) states s_t.
        actions: (T, A) estimated actions ã_t.
        weights: (T,) training weights w_t (>= 0).
        k: chunk length.

    Returns:
        inputs (T, S) = states; targets (T, k, A) with ``targets[t, i] = actions[t + i]``;
        mask (T, k) with ``mask[t, i] = weights[t + i]``. Where t + i >= T the target is 0 and
        the mask is 0, so it never counts.
    """
    states = np.asarray(states, dtype=np.float32)
    actions = np.asarray(actions, dtype=np.float32)
    weights = np.asarray(weights, dtype=np.float32)
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if states.ndim != 2 or actions.ndim != 2 or weights.ndim != 1:
        raise ValueError("states must be (T, S), actions (T, A) and weights (T,)")
    T = states.shape[0]
    if actions.shape[0] != T or weights.shape[0] != T:
        raise ValueError(
            f"length mismatch: states {T}, actions {actions.shape[0]}, weights {weights.shape[0]}"
        )
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(actions))):
        raise ValueError("states and actions must be finite")
    if not np.all(np.isfinite(weights)) or np.any(weights < 0):
        raise ValueError("weights must be finite and >= 0")

    targets = np.zeros((T, k, actions.shape[1]), dtype=np.float32)
    mask = np.zeros((T, k), dtype=np.float32)
    for i in range(min(k, T)):
        targets[: T - i, i] = actions[i:]
        mask[: T - i, i] = weights[i:]
    return states.copy(), targets, mask


def weighted_stats(
    x: np.ndarray, w: np.ndarray, floor: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Normalisation statistics: weighted mean and std over rows of x (N, D) with weights w
    (N,), float32 (D,) each; std floored at ``floor`` (default: in physical units for 6-D
    poses and twists, :data:`STD_FLOOR` otherwise)."""
    w = w.astype(np.float64) / w.sum()
    mean = w @ x
    std = np.sqrt(w @ (x - mean) ** 2)
    if floor is None:
        floor = POSE_STD_FLOOR if x.shape[1] == len(POSE_STD_FLOOR) else STD_FLOOR
    return mean.astype(np.float32), np.maximum(std, floor).astype(np.float32)


def train_policy(
    episodes: list[dict[str, np.ndarray]],
    *,
    k: int = PolicyTrainingConfig.k,
    fpl: bool = PolicyTrainingConfig.fpl,
    epochs: int = PolicyTrainingConfig.epochs,
    batch_size: int = PolicyTrainingConfig.batch_size,
    lr: float = PolicyTrainingConfig.lr,
    hidden: int = PolicyTrainingConfig.hidden,
    newest_first: bool = PolicyTrainingConfig.newest_first,
    seed: int = PolicyTrainingConfig.seed,
    progress: bool = True,
    task: TaskSpec | str | None = None,
    fps: float = 20.0,
    robot_limits: dict[str, Any] | None = None,
    corrective_noise: tuple[float, float] | None = PolicyTrainingConfig.corrective_noise,
    correction_gain: float = PolicyTrainingConfig.correction_gain,
    history: int = PolicyTrainingConfig.history,
    direction_noise: float = PolicyTrainingConfig.direction_noise,
    label_lead: float | None = PolicyTrainingConfig.label_lead,
    labels: str = PolicyTrainingConfig.labels,
    normalization_floor: bool = True,
) -> tuple[ChunkingPolicy, dict[str, Any]]:
    """Train a :class:`ChunkingPolicy` with the feasibility-weighted chunked L1 loss
    (defaults: :class:`PolicyTrainingConfig`).

    Args:
        episodes: one dict per demonstration with ``states`` (T, S) in m/rad, ``actions``
            (T, A) in m/s, rad/s and ``weights`` (T,) (w_t; may be absent when ``fpl=False``).
        k: chunk length.
        fpl: feasibility-aware policy learning; ``False`` = BCO / no FPL, all weights 1
            (steps past an episode's end stay masked).
        epochs, batch_size, lr: Adam with a cosine-decayed learning rate. The defaults give
            about 3.5k steps for 30 demonstrations of 200 steps (``benchmarks/policy_step.py``
            times them).
        hidden, newest_first, task, fps, robot_limits: stored in the policy's config.
        seed: seeds the initial weights and the batch order (a private ``torch.Generator``
            and a forked global RNG, so the caller's RNG state is left untouched); same seed,
            same data, same thread count -> bitwise the same parameters.
        progress: show a tqdm bar over the epochs.
        corrective_noise: std (m, rad) of the corrective augmentation's perturbations of
            pose states (module docstring); None turns it off. Needs 6-D pose states and
            twist actions.
        correction_gain: the augmentation's correction (1/s).
        history: control steps over which the policy sees the direction of travel
            (:class:`ChunkingPolicy`); 0 = the pose alone.
        direction_noise: std of the noise on the direction of travel (module docstring);
            0 turns it off.
        label_lead: time constant (s) of the lag inverted on the actions before training
            (module docstring); None: the robot's response time constant (``task``'s, else
            :func:`~fabco_feasibility.robot_prior.response_time_constant` of ``robot_limits``,
            the default limits' without them); 0: the actions as they are.
        labels: ``"idm"``: learn each episode's ``actions``; ``"commands"``: learn the
            commands that trace its demonstrated path at the speed the robot reaches
            (:func:`fabco_feasibility.robot_prior.demonstration_commands`, from ``states``,
            ``robot_limits`` at ``fps`` and ``task``'s response time constant; module
            docstring): the states become the smoothed path
            retimed to the speed limits, each retimed step takes the weight of the step it
            comes from, and ``actions`` are not needed (``label_lead`` must be 0).
        normalization_floor: floor the pose and twist std in physical units
            (:data:`POSE_STD_FLOOR`); False floors every std at :data:`STD_FLOOR` only (for
            measuring what the floor buys).

    Loss per batch (:func:`fabco_policies.fpl_loss.weighted_chunk_l1`):
    Σ mask·|ã − π(s)| / (Σ mask · A), in normalised action units (the mean absolute error over
    the weighted entries). Normalisation statistics come from the steps
    with w_t > 0 (weighted by w_t) when ``fpl``, from every step otherwise.

    Returns:
        the trained policy (eval mode, on CPU) and a history dict: ``loss`` (per-epoch mean
        loss), ``n_samples`` (training inputs with any weight), ``n_weighted_steps``,
        ``train_time_s``.

    Raises:
        NoFeasibleStepsError: (with ``fpl``) all weights zero.
        ValueError: no episodes, inconsistent shapes.
    """
    if not episodes:
        raise ValueError("no episodes to train on")
    if epochs < 1 or batch_size < 1 or not lr > 0:
        raise ValueError("epochs and batch_size must be >= 1 and lr > 0")

    if not isinstance(history, int) or isinstance(history, bool) or history < 0:
        raise ValueError(f"history must be an integer >= 0, got {history!r}")
    if not direction_noise >= 0:
        raise ValueError(f"direction_noise must be >= 0, got {direction_noise!r}")
    if labels not in LABEL_SOURCES:
        raise ValueError(f"labels must be one of {LABEL_SOURCES}, got {labels!r}")
    spec = None if task is None else task_spec(task)
    if label_lead is None or labels == "commands":
        limits = RobotLimits() if robot_limits is None else RobotLimits.from_dict(robot_limits)
        response = _task_response_time_constant(spec, limits)
    if label_lead is None:
        label_lead = 0.0 if labels == "commands" else response
    if not label_lead >= 0:
        raise ValueError(f"label_lead must be >= 0, got {label_lead!r}")
    if labels == "commands" and label_lead > 0:
        raise ValueError("labels='commands' are commands already: label_lead must be 0")
    inputs, targets, masks, step_actions, step_w = [], [], [], [], []
    features = []
    for n, ep in enumerate(episodes):
        if fpl and "weights" not in ep:
            raise ValueError(f"episode {n} has no 'weights' (needed with fpl=True)")
        states = ep["states"]
        w = np.asarray(ep["weights"] if fpl else np.ones(len(states)), dtype=np.float32)
        if labels == "commands":
            states, actions, w, _ = command_labels(states, w, spec, limits, fps)
        else:
            actions = np.asarray(ep["actions"], dtype=np.float32)
        if label_lead > 0 and actions.ndim == 2 and len(actions):
            actions = lag_lead(actions, 1.0 / fps, label_lead).astype(np.float32)
        x, y, m = make_chunks(states, actions, w, k)
        features.append(history_features(x, history, fps))
        inputs.append(x)
        targets.append(y)
        masks.append(m)
        step_actions.append(np.asarray(actions, dtype=np.float32))
        step_w.append(w)
    if len({x.shape[1] for x in inputs}) != 1 or len({y.shape[2] for y in targets}) != 1:
        raise ValueError("all episodes must share the state and action sizes")

    w_all = np.concatenate(step_w)
    if not w_all.sum() > 0:
        raise NoFeasibleStepsError(
            "no feasible steps to learn from: every training weight is zero "
            "(all demonstrations were rejected by feasibility-aware policy learning)"
        )
    state_dim = inputs[0].shape[1]
    f_all = np.concatenate(features)
    floor = None if normalization_floor else np.float32(STD_FLOOR)
    s_mean, s_std = weighted_stats(f_all[:, :state_dim], w_all, floor)
    a_mean, a_std = weighted_stats(np.concatenate(step_actions), w_all, floor)
    y_all = np.concatenate(targets)
    m_all = np.concatenate(masks)
    keep = m_all.sum(axis=1) > 0  # inputs whose whole chunk is masked add nothing
    y_t = torch.from_numpy((y_all[keep] - a_mean) / a_std)
    m_t = torch.from_numpy(m_all[keep])
    action_dim = y_t.shape[2]
    if corrective_noise is not None:
        if state_dim != 6 or action_dim != 6:
            raise ValueError("corrective_noise needs 6-D pose states and twist actions")
        noise_std = torch.tensor([corrective_noise[0]] * 3 + [corrective_noise[1]] * 3)
        s_std_t, a_std_t = torch.from_numpy(s_std), torch.from_numpy(a_std)

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        policy = ChunkingPolicy(
            state_dim=state_dim,
            action_dim=action_dim,
            k=k,
            hidden=hidden,
            newest_first=newest_first,
            fps=fps,
            task=spec,
            robot_limits=robot_limits,
            history=history,
        )
    policy.set_normalization(s_mean, s_std, a_mean, a_std)
    with torch.no_grad():
        x_t = policy.normalize_features(torch.from_numpy(f_all[keep]))
    n_samples = x_t.shape[0]
    gen = torch.Generator().manual_seed(seed)
    optimiser = torch.optim.Adam(policy.parameters(), lr=lr)
    steps_per_epoch = -(-n_samples // batch_size)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, epochs * steps_per_epoch)

    log: dict[str, Any] = {
        "loss": [],
        "n_samples": int(n_samples),
        "n_weighted_steps": int(np.count_nonzero(w_all)),
    }
    start = time.perf_counter()
    policy.train()
    bar = tqdm(range(epochs), desc="policy", unit="epoch", disable=not progress)
    for _ in bar:
        order = torch.randperm(n_samples, generator=gen)
        loss_sum = torch.zeros(())
        weight_sum = torch.zeros(())
        for b in range(steps_per_epoch):
            idx = order[b * batch_size : (b + 1) * batch_size]
            m = m_t[idx]
            x_b, y_b = x_t[idx], y_t[idx]
            if corrective_noise is not None:
                pose_b, y_b = corrective_perturbation(
                    x_b[:, :state_dim], y_b, s_std_t, a_std_t, noise_std, correction_gain, gen
                )
                x_b = torch.cat([pose_b, x_b[:, state_dim:]], dim=1)
            if history and direction_noise > 0:
                heading = torch.randn(len(idx), 3, generator=gen) * direction_noise
                x_b = torch.cat([x_b[:, :state_dim], x_b[:, state_dim:] + heading], dim=1)
            loss, weighted, denom = weighted_chunk_l1(policy(x_b), y_b, m)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            scheduler.step()
            loss_sum += weighted.detach()
            weight_sum += denom
        epoch_loss = float(loss_sum / weight_sum)
        log["loss"].append(epoch_loss)
        bar.set_postfix(loss=f"{epoch_loss:.4f}")
    log["train_time_s"] = time.perf_counter() - start
    policy.eval()
    policy.reset()
    return policy, log


def plot_loss_curve(history: dict[str, Any], path: str | Path) -> Path:
    """Save the per-epoch training loss of ``history`` (from :func:`train_policy`) as a PNG."""
    loss = np.asarray(history["loss"], dtype=float)
    if loss.size == 0:
        raise ValueError("history has no loss values")
    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(np.arange(1, loss.size + 1), loss)
    ax.set_xlabel("epoch")
    ax.set_ylabel("weighted L1 loss (normalised actions)")
    if np.all(loss > 0):
        ax.set_yscale("log")
    ax.set_title("policy training loss")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
