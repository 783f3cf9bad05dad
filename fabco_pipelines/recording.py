"""Demonstration sessions with feasibility feedback, recorded as LeRobot datasets.

A session is one demonstrator performing M demonstrations of a task in the env's
demonstration mode under one feedback condition (:data:`CONDITIONS`):

- every pose goes through the online estimator (:class:`fabco_dynamics.online.OnlineFeasibility`);
  under ``haptic`` and ``visuo-haptic`` its PWM value drives the haptic device while the
  motion is performed (one step late: step t is scored when pose t+1 arrives);
- after each demonstration, under ``visual`` and ``visuo-haptic``, the visual feedback
  figure (the path coloured by f_t, f_{t,d} per component over time) is saved as PNG and shown
  to the demonstrator (a simulated demonstrator reviews it);
- a demonstration is recorded whole, up to the demonstrator's own end (the end of a replay
  file, the stream's stop, a simulated or scripted demonstrator's end of motion), never cut
  at the task's completion; its sidecar entry says whether the task was completed
  (``success``) and at which frame first (``success_frame``);
- every demonstration is labelled offline by the same models (IDM actions, f_t, f_{t,d},
  weights with kappa and gamma, s_PWM with tau) and saved as one episode; its sidecar entry
  holds the condition, subject, demonstrator, demonstration index, the pose source's noise
  (``pose_noise``, m: the estimator is calibrated for it), sigma_f / kappa / gamma / tau /
  aggregation, the dynamics models used and the env's task checks.

``haptic.pwm`` holds s_PWM of every step under every condition (it is a label, like
``feasibility``); whether the handle actually vibrated is the condition. Demonstrators:
``sim`` (a :class:`fabco_demonstrators.simulated.SimulatedDemonstrator` for ``--subject``;
``sim:oracle`` / ``sim:feedback`` pick its subject model, ``sim`` is the default model),
``replay:FILE_OR_DIR`` (CSV/NPZ files, one per demonstration), ``lsl:STREAM`` (a live
motion-capture stream; a demonstration ends when the stream stops, no sample for the
source's timeout, or at the env's time limit) and ``scripted`` (the task's hand-made
feasible path with seeded variation,
:func:`fabco_demonstrators.scripted.scripted_demonstration`: demonstration ``index`` is
drawn from ``(seed, index)``; it ignores feedback).

Resuming: a session on a root that already holds episodes of the same subject, condition
and demonstrator continues at the next demonstration index. A simulated demonstrator's
state (what it learnt from earlier feedback) is restored by re-performing the earlier
demonstrations without writing, which also checks that they reproduce the saved poses.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.feedback_figure import plot_feedback
from fabco_datasets.validation import INFO_PATH, MIN_EPISODE_LENGTH, check_valid_dataset
from fabco_datasets.writer import FabcoDatasetWriter
from fabco_demonstrators.haptics import HapticDevice, open_haptics
from fabco_demonstrators.pose_sources import (
    DEFAULT_CAPTURE_NOISE,
    LSLSource,
    ReplaySource,
    checked_pose_noise,
)
from fabco_demonstrators.scripted import POSITION_NOISE, scripted_demonstration
from fabco_demonstrators.simulated import DEFAULT_MODEL, SimulatedDemonstrator
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.online import OnlineFeasibility
from fabco_envs.start_poses import check_start_poses
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_feasibility.scores import (
    DEFAULT_GAMMA,
    DEFAULT_KAPPA,
    DEFAULT_TAU,
    haptic_pwm,
    training_weights,
)
from fabco_hub.models import load_model
from fabco_pipelines.cli_support import check_output_dir, follow_link

CONDITIONS = ("none", "visual", "haptic", "visuo-haptic")
HAPTIC_CONDITIONS = ("haptic", "visuo-haptic")
VISUAL_CONDITIONS = ("visual", "visuo-haptic")
DEMONSTRATION_STEPS = 600
"""Time limit of one demonstration (steps; 30 s at 20 Hz): people take longer than robots."""


@dataclass(frozen=True)
class SessionConfig:
    """How a session is recorded and labelled: the one home of these defaults
    (:func:`record_session` and ``fabco-dataset record`` read them from here; kappa, gamma
    and tau are :mod:`fabco_feasibility.scores`'s)."""

    haptics: str = field(
        default="record", metadata={"help": "record (no device) or serial:PORT[@BAUD]"}
    )
    kappa: float = field(default=DEFAULT_KAPPA, metadata={"help": "step-weight threshold on f_t"})
    gamma: int = field(
        default=DEFAULT_GAMMA, metadata={"help": "episode-weight run length (steps)"}
    )
    tau: float = field(default=DEFAULT_TAU, metadata={"help": "haptic threshold on 1 - f_t"})
    seed: int = field(default=0, metadata={"help": "seed of a simulated or scripted demonstrator"})
    pose_noise: float | None = field(
        default=None,
        metadata={
            "help": "std (m) of the position noise of the pose source (capture and tremor), "
            "which the estimator is calibrated for; unset: the source's own (replay and lsl "
            f"{DEFAULT_CAPTURE_NOISE * 1000:g} mm, scripted {POSITION_NOISE * 1000:g} mm, a "
            "simulated subject its tremor)"
        },
    )


@dataclass(frozen=True)
class DemoSummary:
    """What one demonstration gave: length (steps), mean f_t, share of steps with vibration
    (s_PWM > 0), the env's task checks, and the feedback figure (visual conditions)."""

    index: int
    length: int
    mean_f: float
    vibration_share: float
    workspace_violation: bool
    obstacle_contact: bool
    success: bool
    figure: Path | None
    start_pose: tuple[float, ...] | None = None
    """The requested start pose (m, rad), or None for the usual start."""
    previous_mean_f: tuple[float, ...] = ()
    """Mean f_t of the subject's earlier demonstrations in this session, oldest first."""


IMPROVING_SLOPE = 0.01
"""Least-squares slope of mean f_t per demonstration beyond which a session counts as
improving (or, below its negative, as getting worse); set a priori, not fitted to sessions."""
MIN_TREND_DEMOS = 3
"""Demonstrations a session needs before :func:`session_trend` calls a trend."""


@dataclass(frozen=True)
class SessionTrend:
    """Whether a subject improves over a session: ``verdict`` is ``"improving"``,
    ``"steady"``, ``"getting worse"`` or ``"too few demonstrations"``; ``slope`` the
    least-squares change of mean f_t per demonstration, ``first`` and ``last`` the mean f_t
    of the first and the last demonstration."""

    verdict: str
    slope: float
    first: float
    last: float
    demonstrations: int

    def sentence(self) -> str:
        """One line for the session summary."""
        if self.verdict == "too few demonstrations":
            return (
                f"improvement: {self.demonstrations} demonstration(s), too few to tell "
                f"(needs {MIN_TREND_DEMOS})"
            )
        return (
            f"improvement: {self.verdict} — mean f_t {self.first:.3f} (first) → {self.last:.3f} "
            f"(last), {self.slope:+.3f} per demonstration over {self.demonstrations}"
        )


def session_trend(mean_f: list[float] | tuple[float, ...] | np.ndarray) -> SessionTrend:
    """The trend of a session's per-demonstration mean f_t, oldest first
    (:data:`IMPROVING_SLOPE`, :data:`MIN_TREND_DEMOS`)."""
    values = np.asarray(mean_f, dtype=float)
    if values.ndim != 1 or not np.all(np.isfinite(values)):
        raise ValueError("mean_f must be a 1-D sequence of finite values")
    n = len(values)
    if n < MIN_TREND_DEMOS:
        first = float(values[0]) if n else float("nan")
        last = float(values[-1]) if n else float("nan")
        return SessionTrend("too few demonstrations", float("nan"), first, last, n)
    slope = float(np.polyfit(np.arange(n), values, 1)[0])
    if slope >= IMPROVING_SLOPE:
        verdict = "improving"
    elif slope <= -IMPROVING_SLOPE:
        verdict = "getting worse"
    else:
        verdict = "steady"
    return SessionTrend(verdict, slope, float(values[0]), float(values[-1]), n)


@dataclass(frozen=True)
class Labels:
    """Offline labels of a demonstration of T poses (see :func:`label_demonstration`)."""

    actions: np.ndarray
    f_t: np.ndarray
    f_td: np.ndarray
    weight: np.ndarray
    pwm: np.ndarray


def label_demonstration(
    models: DynamicsModels,
    poses: np.ndarray,
    kappa: float = DEFAULT_KAPPA,
    gamma: int = DEFAULT_GAMMA,
    tau: float = DEFAULT_TAU,
) -> Labels:
    """IDM actions (T, 6), f_t (T,), f_{t,d} (T, 6), weights w_t (T,) and s_PWM (T,)."""
    result = models.feasibility(poses)
    return Labels(
        result.actions,
        result.f_t,
        result.f_td,
        training_weights(result.f_t, kappa, gamma),
        haptic_pwm(result.f_t, tau),
    )


class _Performer:
    """Turns a demonstrator spec into demonstrations performed one pose at a time."""

    def __init__(
        self,
        spec: str,
        task: TaskSpec,
        subject: int,
        seed: int,
        fps: float,
        population: int = 0,
        simulated: SimulatedDemonstrator | None = None,
        pose_noise: float | None = None,
    ) -> None:
        kind, _, argument = spec.partition(":")
        noise = DEFAULT_CAPTURE_NOISE if pose_noise is None else checked_pose_noise(pose_noise)
        self.kind = kind
        self.task, self.seed, self.fps = task, seed, fps
        if kind == "sim" and simulated is not None:
            simulated.seed = seed
            self.sim = simulated
        elif kind == "sim":
            self.sim = SimulatedDemonstrator(
                task,
                subject,
                seed=seed,
                fps=fps,
                population=population,
                model=argument or DEFAULT_MODEL,
            )
        elif kind == "replay":
            if not argument:
                raise ValueError("--demonstrator replay:FILE_OR_DIR needs a path")
            # Every file is read and checked before anything is written.
            source = ReplaySource(argument, fps=fps, pose_noise=noise)
            self.recorded = source.demonstrations()
            self.paths = source.paths
        elif kind == "lsl":
            if not argument:
                raise ValueError("--demonstrator lsl:STREAM needs a stream name")
            self.stream = LSLSource(argument, fps=fps, pose_noise=noise)
        elif kind != "scripted":
            raise ValueError(
                f"unknown demonstrator {spec!r}: use sim[:MODEL], scripted, replay:PATH or "
                "lsl:STREAM"
            )

        self.pose_noise = noise
        """Std (m) of the position noise of these demonstrations (the source's)."""
        if pose_noise is None and kind == "sim":
            self.pose_noise = self.sim.pose_noise
        elif pose_noise is None and kind == "scripted":
            self.pose_noise = POSITION_NOISE

    def check_replay(self, env: gym.Env, episodes: int) -> None:
        """Raise ``ValueError`` naming the file unless each replayed demonstration to be
        used can be performed whole: at least 2 poses, every pose inside the env's
        observation volume, no more poses than the demonstration time limit."""
        if self.kind != "replay":
            return
        space = env.unwrapped.action_space
        for path, poses in list(zip(self.paths, self.recorded, strict=True))[:episodes]:
            if len(poses) < MIN_EPISODE_LENGTH:
                raise ValueError(
                    f"{path}: {len(poses)} pose(s) at {self.fps:g} Hz, a demonstration needs at "
                    f"least {MIN_EPISODE_LENGTH}"
                )
            if len(poses) > DEMONSTRATION_STEPS:
                raise ValueError(
                    f"{path}: {len(poses)} poses at {self.fps:g} Hz "
                    f"({len(poses) / self.fps:g} s), longer than the {DEMONSTRATION_STEPS}-step "
                    "limit of a demonstration: it would be cut off (t in ms?)"
                )
            outside = np.flatnonzero(np.any((poses < space.low) | (poses > space.high), axis=1))
            if outside.size:
                i = int(outside[0])
                raise ValueError(
                    f"{path}: pose {i} ({', '.join(f'{v:.4g}' for v in poses[i])}) lies outside "
                    f"{self.task.env_id}'s observation volume (m, rad)"
                )

    def available(self) -> int | None:
        """How many demonstrations a replay holds (None: unlimited)."""
        return len(self.recorded) if self.kind == "replay" else None

    def perform(
        self, index: int, feedback: Callable[[], float], start: np.ndarray | None = None
    ) -> Iterator[np.ndarray]:
        """Poses of demonstration ``index``; ``feedback()`` is the current haptic duty;
        ``start`` the requested start pose (a simulated subject starts there; a person
        streaming over LSL is shown it)."""
        if self.kind == "sim":
            pose = self.sim.begin(index, start)
            while pose is not None:
                yield pose
                pose = self.sim.next_pose(feedback())
        elif self.kind == "replay":
            yield from self.recorded[index]
        elif self.kind == "scripted":
            yield from scripted_demonstration(self.task, index, self.seed, self.fps)
        else:
            yield from self.stream.poses()

    def review(self, poses: np.ndarray, labels: Labels) -> None:
        if self.kind == "sim":
            self.sim.review(poses, labels.f_t, labels.f_td)


def _perform_demonstration(
    env: gym.Env,
    performer: _Performer,
    index: int,
    estimator: OnlineFeasibility,
    haptics: HapticDevice | None,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Perform one demonstration through the env's demonstration mode, every pose until the
    demonstrator's own end (or the time limit), never cut at the task's completion; return
    its poses and the env's final info plus ``success_frame``, the index of the first frame
    at which the task counted as complete (None: never). ``haptics`` None: no vibration
    reaches the demonstrator; ``start`` the requested start pose."""
    estimator.reset()
    duty = 0.0

    def feedback() -> float:
        return duty

    poses: list[np.ndarray] = []
    info: dict[str, Any] = {}
    done = False
    success_frame = None
    for pose in performer.perform(index, feedback, start):
        pose = np.asarray(pose, dtype=float)
        if poses:
            _, _, terminated, truncated, info = env.step(pose)
            done = terminated or truncated
        else:
            _, info = env.reset(options={"initial_pose": pose})
        if success_frame is None and info.get("is_success", False):
            success_frame = len(poses)
        poses.append(pose)
        step = estimator.update(pose)
        if step is not None and haptics is not None:
            duty = step.pwm
            haptics.send(duty)
        if done:
            break
    if haptics is not None:
        haptics.send(0.0)
    return np.array(poses), {**info, "success_frame": success_frame}


def record_session(
    env_id: TaskSpec | str,
    condition: str,
    demonstrator: str,
    *,
    subject: int,
    episodes: int,
    dynamics: str | Path,
    root: Path,
    repo_id: str | None = None,
    haptics: str = SessionConfig.haptics,
    figures_dir: Path | None = None,
    kappa: float = SessionConfig.kappa,
    gamma: int = SessionConfig.gamma,
    tau: float = SessionConfig.tau,
    seed: int = SessionConfig.seed,
    population: int = 0,
    progress: bool = True,
    on_demo: Callable[[DemoSummary], None] | None = None,
    simulated: SimulatedDemonstrator | None = None,
    start_poses: np.ndarray | None = None,
    pose_noise: float | None = SessionConfig.pose_noise,
    figures: bool = True,
    commit_every: int = 1,
    dynamics_label: str | None = None,
) -> list[DemoSummary]:
    """Record ``episodes`` demonstrations (in total for this subject, condition and
    demonstrator at ``root``) and return a summary of each one recorded now (defaults:
    :class:`SessionConfig`).

    Args:
        env_id: the task env (its demonstration mode is used).
        condition: one of :data:`CONDITIONS`.
        demonstrator: ``sim`` (``sim:feedback`` / ``sim:oracle``: a subject model),
            ``scripted``, ``replay:FILE_OR_DIR`` or ``lsl:STREAM``.
        subject: subject id (draws a simulated subject; recorded in the sidecar).
        episodes: demonstrations in the session.
        dynamics: the folder (or Hub repo id) of trained dynamics models.
        dynamics_label: how each episode's sidecar entry names them (default
            ``str(dynamics)``); a study names them relative to its folder, so that a session
            recorded in another folder (a Ray worker's) writes the same bytes.
        root: the dataset folder (created, or resumed when it holds a compatible dataset).
        repo_id: dataset name (default: the folder name).
        haptics: the haptic device spec (``record``, ``serial:PORT[@BAUD]``); used under the
            haptic conditions only.
        figures_dir: where the visual feedback PNGs go (default ``root/../figures``).
        kappa, gamma, tau: FABCO thresholds of the labels.
        seed: seeds a simulated demonstrator's motion.
        population: which population the simulated subjects come from
            (:meth:`fabco_demonstrators.simulated.SubjectParams.draw`).
        progress: a tqdm bar over demonstrations.
        on_demo: called with each demonstration's summary as soon as it is saved.
        simulated: with ``demonstrator`` ``sim``, this simulated subject continues (keeping
            what it learnt in earlier sessions) instead of a fresh one; its per-demonstration
            seed becomes ``seed``.
        start_poses: (M, 6) start poses (m, rad, checked against the reach of a person and
            the robot, :func:`fabco_envs.start_poses.check_start_poses`), one per
            demonstration recorded now, in order (``fabco-dataset suggest-starts``); the
            simulated demonstrator starts there, a person streaming over LSL is shown the next
            one in the feedback figure (visual conditions) and in the summary. Stored in the
            sidecar as ``start_pose``. Scripted and replayed demonstrations cannot take them.
        pose_noise: std (m) of the pose source's position noise; the online and offline
            labels use the models calibrated for it
            (:meth:`fabco_dynamics.models.DynamicsModels.at_pose_noise`), and the sidecar
            keeps it as ``pose_noise``. None: the source's own (:class:`SessionConfig`).
        figures: render the visual conditions' feedback figure (a person looks at it; a
            simulated subject reads the labels and never opens it, so a study can skip it).
        commit_every: demonstrations written to the dataset per commit (>= 1). 1 makes each
            one durable as soon as it is done, so a stopped session resumes after it (what a
            person's session needs); more save the per-commit cost, and a process killed
            in between loses the demonstrations not yet committed.

    Under the visual conditions the feedback figure also shows the subject's earlier
    demonstrations of this session (their mean f_t and the change).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    if isinstance(commit_every, bool) or not isinstance(commit_every, int) or commit_every < 1:
        raise ValueError(f"commit_every must be an integer >= 1, got {commit_every!r}")
    given = Path(root)
    if given.exists() and not given.is_dir():
        raise ValueError(f"--root {given} is a file, not a dataset folder")
    root = follow_link(given, "--root")
    figures_dir = Path(figures_dir) if figures_dir is not None else given.parent / "figures"
    if figures and condition in VISUAL_CONDITIONS:
        check_output_dir(figures_dir, "--figures")
    spec = task_spec(env_id)
    models = load_model(DynamicsModels, str(dynamics), expected_task=spec.env_id)
    env = gym.make(spec.env_id, mode="demonstration", max_episode_steps=DEMONSTRATION_STEPS)
    fps = round(env.metadata["render_fps"])
    models.check_compatible(spec.env_id, fps, env.unwrapped.robot_limits)
    performer = _Performer(
        demonstrator, spec, subject, seed, fps, population, simulated, pose_noise
    )
    models = models.at_pose_noise(performer.pose_noise)
    if performer.available() is not None and performer.available() < episodes:
        raise ValueError(
            f"{demonstrator} holds {performer.available()} demonstrations, {episodes} requested"
        )
    performer.check_replay(env, episodes)
    if start_poses is not None:
        if performer.kind not in ("sim", "lsl"):
            raise ValueError(
                f"start poses apply to the sim and lsl demonstrators, not {demonstrator!r} "
                "(its poses are fixed)"
            )
        start_poses = check_start_poses(spec, start_poses)
    fresh = not root.exists() or not any(root.iterdir())
    existed = root.exists()
    estimator = OnlineFeasibility(models, tau)
    meta_base = {
        "condition": condition,
        "subject": subject,
        "demonstrator": demonstrator,
        "population": population,
        "pose_noise": performer.pose_noise,
        "sigma_f": models.sigma_f.tolist(),
        "kappa": kappa,
        "gamma": gamma,
        "tau": tau,
        "aggregation": models.aggregation,
        "estimator": models.estimator,
        "dynamics": str(dynamics) if dynamics_label is None else dynamics_label,
    }
    workspace = spec.workspace
    device = open_haptics(haptics) if condition in HAPTIC_CONDITIONS else None
    summaries: list[DemoSummary] = []
    pending: list[tuple[tuple[dict[str, np.ndarray], str, dict[str, Any]], DemoSummary]] = []
    try:
        with FabcoDatasetWriter.open(
            root,
            repo_id or given.name,
            "demonstrations",
            task=spec.env_id,
            robot_limits=env.unwrapped.robot_limits,
            fps=fps,
        ) as writer:
            if not fresh:
                check_valid_dataset(root)  # the earlier demonstrations are read back below
            done = _replay_earlier(
                root, meta_base, performer, env, estimator, models, (kappa, gamma, tau)
            )
            history = _session_mean_f(root, meta_base)
            if start_poses is not None and len(start_poses) < episodes - done:
                raise ValueError(
                    f"{len(start_poses)} start pose(s) for the {episodes - done} demonstration(s) "
                    "to record"
                )
            bar = tqdm(
                range(done, episodes),
                initial=done,
                total=episodes,
                disable=not progress,
                desc=f"{condition} subject {subject}",
                unit="demo",
            )
            for index in bar:
                start = None if start_poses is None else start_poses[index - done]
                following = index + 1 - done
                next_start = (
                    start_poses[following]
                    if start_poses is not None
                    and following < min(len(start_poses), episodes - done)
                    else None
                )
                poses, info = _perform_demonstration(
                    env, performer, index, estimator, device, start
                )
                labels = label_demonstration(models, poses, kappa, gamma, tau)
                figure = None
                if figures and condition in VISUAL_CONDITIONS:
                    figure = plot_feedback(
                        poses,
                        labels.f_t,
                        labels.f_td,
                        figures_dir / f"{given.name}_demo{index:03d}.png",
                        workspace=workspace,
                        title=(
                            f"{spec.env_id} subject {subject}, {condition}, demonstration {index}"
                        ),
                        fps=fps,
                        previous_mean_f=history,
                        next_start=next_start,
                    )
                if condition in VISUAL_CONDITIONS:
                    performer.review(poses, labels)
                checks = {
                    "workspace_violation": bool(info.get("workspace_violation", False)),
                    "obstacle_contact": bool(info.get("obstacle_contact", False)),
                    "success": info["success_frame"] is not None,
                }
                extra = {} if start is None else {"start_pose": [float(v) for v in start]}
                meta = {
                    **meta_base,
                    "demonstration_index": index,
                    **checks,
                    "success_frame": info["success_frame"],
                    **extra,
                }
                summary = DemoSummary(
                    index,
                    len(poses),
                    float(labels.f_t.mean()),
                    float(np.mean(labels.pwm > 0)),
                    figure=figure,
                    **checks,
                    start_pose=None if start is None else tuple(float(v) for v in start),
                    previous_mean_f=tuple(history),
                )
                history.append(summary.mean_f)
                pending.append(((_frames(poses, labels, spec), spec.text, meta), summary))
                if len(pending) == commit_every or index == episodes - 1:
                    writer.write_episodes([episode for episode, _ in pending])
                    for _, committed in pending:
                        summaries.append(committed)
                        if on_demo is not None:
                            on_demo(committed)
                    pending.clear()
    except BaseException:
        if fresh and not summaries:
            _remove_fresh_dataset(root, existed)
        raise
    finally:
        if device is not None:
            device.close()
        env.close()
    return summaries


def _remove_fresh_dataset(root: Path, existed: bool) -> None:
    """Undo the creation of a dataset at ``root`` that never got an episode: a failed first
    record leaves ``root`` as it was (absent, or an empty folder)."""
    try:
        committed = int(json.loads((root / INFO_PATH).read_text())["total_episodes"])
    except (OSError, ValueError, KeyError, TypeError):
        committed = 0
    if committed == 0 and root.is_dir():
        shutil.rmtree(root)
        if existed:
            root.mkdir()


def _frames(poses: np.ndarray, labels: Labels, spec: TaskSpec) -> dict[str, np.ndarray]:
    target = np.asarray(spec.env_class.target, dtype=np.float32)
    return {
        "observation.state": poses.astype(np.float32),
        "observation.environment_state": np.broadcast_to(target, (len(poses), 3)),
        "action": labels.actions.astype(np.float32),
        "feasibility": labels.f_t.astype(np.float32),
        "feasibility.pose": labels.f_td.astype(np.float32),
        "weight": labels.weight.astype(np.float32),
        "haptic.pwm": labels.pwm.astype(np.float32),
    }


def _session_mean_f(root: Path, meta: dict[str, Any]) -> list[float]:
    """Mean f_t of this session's demonstrations already at ``root``, by demonstration index."""
    if not (root / "meta" / "info.json").is_file():
        return []
    sidecar = read_sidecar(root)
    keys = ("condition", "subject", "demonstrator")
    mine = {
        int(k): e["demonstration_index"]
        for k, e in sidecar["episodes"].items()
        if all(e.get(key) == meta[key] for key in keys)
    }
    if not mine:
        return []
    episodes = load_episodes(root, required=("feasibility",))
    by_demo = {
        mine[e["episode_index"]]: float(np.mean(e["feasibility"]))
        for e in episodes
        if e["episode_index"] in mine
    }
    return [by_demo[d] for d in sorted(by_demo)]


def _replay_earlier(
    root: Path,
    meta: dict[str, Any],
    performer: _Performer,
    env: gym.Env,
    estimator: OnlineFeasibility,
    models: DynamicsModels,
    thresholds: tuple[float, int, float],
) -> int:
    """Demonstrations of this session already at ``root``; restores a simulated
    demonstrator's state by performing them again (checked against the saved poses)."""
    if not (root / "meta" / "info.json").is_file():
        return 0
    sidecar = read_sidecar(root)
    keys = ("condition", "subject", "demonstrator")
    mine = sorted(
        (int(k), e["demonstration_index"])
        for k, e in sidecar["episodes"].items()
        if all(e.get(key) == meta[key] for key in keys)
    )
    if not mine:
        return 0
    if [d for _, d in mine] != list(range(len(mine))):
        raise ValueError(f"{root}: this session's demonstration indices are not 0..n-1: {mine}")
    if performer.kind == "sim":
        saved = {e["episode_index"]: e for e in load_episodes(root)}
        haptics = None if meta["condition"] not in HAPTIC_CONDITIONS else open_haptics("record")
        for episode_index, demo_index in mine:
            start = sidecar["episodes"][str(episode_index)].get("start_pose")
            poses, _ = _perform_demonstration(env, performer, demo_index, estimator, haptics, start)
            recorded = saved[episode_index]["observation.state"]
            if poses.shape != recorded.shape or not np.allclose(poses, recorded, atol=1e-6):
                raise ValueError(
                    f"{root}: demonstration {demo_index} does not reproduce (another seed or "
                    "version of the simulated demonstrator?); record into a new folder"
                )
            if meta["condition"] in VISUAL_CONDITIONS:
                performer.review(poses, label_demonstration(models, poses, *thresholds))
    return len(mine)
