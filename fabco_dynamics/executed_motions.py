"""Ground truth by execution: candidate motions run on the task's env, which decides whether
the robot could do them, scored by the feasibility estimator from their poses alone.

A candidate motion is a pose sequence (T, 6) at the task's rate, of one of the kinds of
:data:`MOTION_KINDS`, drawn with seeded parameters that straddle what the robot can do:

- ``translation``: minimum-jerk legs through 2-3 random points of the task volume (the
  workspace less :data:`VOLUME_MARGIN`), the tool held at the task's start orientation; each
  motion's peak speed is ``U(0.5, 2.2)`` times the robot's linear speed limit;
- ``rotation``: at a random point of the task volume the tool turns by ``U(0.3, 1.2)`` rad
  about a random axis and back (minimum-jerk, slerped), at a peak angular speed of
  ``U(0.5, 2.2)`` times the robot's angular speed limit;
- ``workspace_exit``: from a random point of the task volume, a minimum-jerk move at a
  feasible ``U(0.3, 0.7)`` of the speed limit to a point ``U(-30, 60)`` mm past a random
  face of the workspace (a side or the top; negative: that far inside it), a 0.3 s hold,
  and back.

Each motion is executed in the task's robot env (:func:`fabco_envs.robot_episodes.make_robot_env`:
robot mode, the obstacles out of collision, no time limit) from its first pose by a tracker
that feeds forward the commands reproducing the motion through the robot's response lag
plus pose feedback (:func:`execute`), and held :data:`SETTLE_STEPS` steps at its last pose.
The env's verdict: the robot could **not** do the motion when the episode ended before the
motion did (left the workspace, an arm fault) or when the executed pose fell more than
:data:`MAX_POSITION_ERROR` / :data:`MAX_ROTATION_ERROR` behind the motion's pose at the same
time. The estimator never sees the execution: it scores the
motion's poses (with the pose source's noise, if any) and a motion's score is the
5th percentile of its f_t (:func:`motion_score`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from fabco_dynamics.held_out import auroc
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import noisy_poses
from fabco_envs.robot import RobotLimits
from fabco_envs.robot_episodes import make_robot_env
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_envs.tracking import minimum_jerk
from fabco_feasibility.robot_prior import lag_inverted_twist, response_time_constant

MOTION_KINDS = ("translation", "rotation", "workspace_exit")
VOLUME_MARGIN = 0.03
"""How far (m) inside the workspace's sides and top the motions' points are drawn."""
SPEED_FACTORS = (0.5, 2.2)
"""Range of a translation's or rotation's peak speed, times the robot's speed limit."""
EXIT_DISTANCE = (-0.03, 0.06)
"""Range (m) of how far past a workspace face a ``workspace_exit`` goes (negative: inside)."""
MAX_POSITION_ERROR = 0.02
"""Tracking error (m) past which the robot did not follow the motion."""
MAX_ROTATION_ERROR = 0.2
"""Tracking error (rad, rotation angle) past which the robot did not follow the motion."""
TRACKING_GAIN = 4.0
"""Gain (1/s) of the tracker's pose feedback (the robot data's tracker's)."""
SETTLE_STEPS = 10
"""Steps the tracker holds the last pose after the motion (its error is still checked)."""
SCORE_QUANTILE = 0.05
"""A motion's score is this quantile of its steps' f_t."""


@dataclass(frozen=True)
class CandidateMotion:
    """A motion to execute: its ``kind`` and ``poses`` (T, 6) in m and rad."""

    kind: str
    poses: np.ndarray


@dataclass(frozen=True)
class Execution:
    """The env's verdict on one motion: ``followed`` (the robot did it), whether the episode
    ``ended_early``, the largest tracking errors (m, rad) and the ``executed`` poses
    (T', 6): the robot's pose after each step, ``executed[k]`` against the motion's pose
    ``k + 1`` (then its last pose, held)."""

    followed: bool
    ended_early: bool
    position_error: float
    rotation_error: float
    executed: np.ndarray


def _volume(spec: TaskSpec) -> tuple[np.ndarray, np.ndarray]:
    """The task volume's corners: the workspace shrunk by :data:`VOLUME_MARGIN` on every side,
    the table's too."""
    low, high = (np.asarray(c, dtype=float) for c in spec.workspace)
    return low + VOLUME_MARGIN, high - VOLUME_MARGIN


def _leg(a: np.ndarray, b: np.ndarray, peak: float, dt: float) -> np.ndarray:
    """Minimum-jerk positions (N, 3) from ``a`` to ``b`` (excluding ``a``) at peak speed
    ``peak`` (m/s)."""
    steps = max(2, int(np.ceil(1.875 * np.linalg.norm(b - a) / (peak * dt))))
    s = minimum_jerk(np.linspace(0.0, 1.0, steps + 1)[1:])[:, None]
    return a + s * (b - a)


def _hold(pose: np.ndarray, seconds: float, dt: float) -> np.ndarray:
    return np.repeat(pose[None], max(1, round(seconds / dt)), axis=0)


def candidate_motion(kind: str, spec: TaskSpec, rng: np.random.Generator) -> CandidateMotion:
    """One motion of ``kind`` (:data:`MOTION_KINDS`) for the task, drawn from ``rng`` (module
    docstring); it starts and ends at rest (0.25 s holds)."""
    if kind not in MOTION_KINDS:
        raise ValueError(f"kind must be one of {MOTION_KINDS}, got {kind!r}")
    dt = 1.0 / spec.fps
    limits = RobotLimits()  # the robot env's (make_robot_env's default)
    speed_limit, turn_limit = limits.max_linear_speed, limits.max_angular_speed
    low, high = _volume(spec)
    angles = np.asarray(spec.env_class.initial_pose, dtype=float)[3:]
    start = rng.uniform(low, high)
    if kind == "translation":
        peak = rng.uniform(*SPEED_FACTORS) * speed_limit
        points = [start, *(rng.uniform(low, high) for _ in range(int(rng.integers(2, 4))))]
        legs = [_leg(a, b, peak, dt) for a, b in zip(points[:-1], points[1:], strict=True)]
        positions = np.vstack([points[0][None], *legs])
        poses = np.column_stack([positions, np.repeat(angles[None], len(positions), axis=0)])
    elif kind == "rotation":
        peak = rng.uniform(*SPEED_FACTORS) * turn_limit
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.3, 1.2)
        base = Rotation.from_euler("xyz", angles)
        turned = Rotation.from_rotvec(axis * angle) * base
        steps = max(2, int(np.ceil(1.875 * angle / (peak * dt))))
        s = minimum_jerk(np.linspace(0.0, 1.0, steps + 1))
        slerp = Slerp([0.0, 1.0], Rotation.concatenate([base, turned]))
        out = slerp(s).as_euler("xyz")
        eulers = np.vstack([out, out[::-1][1:]])
        poses = np.column_stack([np.repeat(start[None], len(eulers), axis=0), eulers])
    else:
        wlow, whigh = (np.asarray(c, dtype=float) for c in spec.workspace)
        face = int(rng.integers(5))  # x-, x+, y-, y+, z+
        axis_index, side = (face // 2, face % 2) if face < 4 else (2, 1)
        target = start.copy()
        past = rng.uniform(*EXIT_DISTANCE)
        target[axis_index] = whigh[axis_index] + past if side else wlow[axis_index] - past
        peak = rng.uniform(0.3, 0.7) * speed_limit
        out_leg = _leg(start, target, peak, dt)
        positions = np.vstack(
            [start[None], out_leg, _hold(target, 0.3, dt), out_leg[::-1][1:], start[None]]
        )
        poses = np.column_stack([positions, np.repeat(angles[None], len(positions), axis=0)])
    poses = np.vstack([_hold(poses[0], 0.25, dt), poses, _hold(poses[-1], 0.25, dt)])
    return CandidateMotion(kind, poses)


def candidate_motions(
    task: TaskSpec | str, per_kind: int, seed: int = 0, kinds: Sequence[str] = MOTION_KINDS
) -> list[CandidateMotion]:
    """``per_kind`` motions of each of ``kinds`` for ``task``; motion i of a kind is drawn
    from ``default_rng((seed, kind's index in MOTION_KINDS, i))``."""
    if unknown := [k for k in kinds if k not in MOTION_KINDS]:
        raise ValueError(f"kind must be one of {MOTION_KINDS}, got {unknown[0]!r}")
    spec = task_spec(task)
    return [
        candidate_motion(kind, spec, np.random.default_rng((seed, MOTION_KINDS.index(kind), i)))
        for kind in kinds
        for i in range(per_kind)
    ]


def _rotation_vector(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of ``R(target) R(current)^T`` for Euler angles (3,) each."""
    return (
        Rotation.from_euler("xyz", target) * Rotation.from_euler("xyz", current).inv()
    ).as_rotvec()


def execute(env: gym.Env, motion: CandidateMotion, spec: TaskSpec | None = None) -> Execution:
    """Run ``motion`` in ``env`` (a robot-mode env of its task made by ``gym.make``, e.g.
    :func:`make_robot_env`; ``spec``: its task, None: looked up by ``env.spec.id``) from its
    first pose; the env's verdict (module docstring).

    The tracker commands ``c_t + TRACKING_GAIN * (p_t - pose_t)`` (the orientation error as
    the rotation vector of ``R(p_t) R(pose_t)^T``), with ``c_t`` the commands that make the
    robot's first-order response reproduce the motion
    (:func:`fabco_feasibility.robot_prior.lag_inverted_twist`, the task's response time
    constant): a motion the robot can make is followed closely, one it cannot make falls
    behind. A first pose the robot cannot start at is a ``ValueError``."""
    base = env.unwrapped
    dt = base.dt
    poses = motion.poses
    if spec is None:
        spec = task_spec(env.spec.id)
    constant = spec.response_time_constant
    if constant is None:
        constant = response_time_constant(base.robot_limits)
    held = np.vstack([poses, np.repeat(poses[-1:], SETTLE_STEPS, axis=0)])
    commands = lag_inverted_twist(held, dt, constant)
    obs, _ = env.reset(seed=0, options={"initial_pose": poses[0]})
    position_error = rotation_error = 0.0
    low, high = env.action_space.low, env.action_space.high
    executed = []
    for k in range(len(held) - 1):
        pose = np.asarray(obs, dtype=float)
        error = np.concatenate([held[k, :3] - pose[:3], _rotation_vector(held[k, 3:], pose[3:])])
        action = np.clip(commands[k] + TRACKING_GAIN * error, low, high)
        obs, _, terminated, truncated, _ = env.step(action.astype(np.float32))
        pose = np.asarray(obs, dtype=float)
        executed.append(pose)
        target = held[k + 1]
        position_error = max(position_error, float(np.linalg.norm(pose[:3] - target[:3])))
        rotation_error = max(
            rotation_error, float(np.linalg.norm(_rotation_vector(target[3:], pose[3:])))
        )
        if (terminated or truncated) and k < len(held) - 2:
            return Execution(False, True, position_error, rotation_error, np.array(executed))
    followed = position_error <= MAX_POSITION_ERROR and rotation_error <= MAX_ROTATION_ERROR
    return Execution(followed, False, position_error, rotation_error, np.array(executed))


def execute_all(task: TaskSpec | str, motions: Sequence[CandidateMotion]) -> list[Execution | None]:
    """:func:`execute` of each motion in one robot env of ``task``; None for a motion whose
    first pose the robot cannot start at (an arm's reach is not a box)."""
    spec = task_spec(task)
    env = make_robot_env(spec)
    try:
        results: list[Execution | None] = []
        for motion in motions:
            reachable = getattr(env.unwrapped, "reachable", None)
            if reachable is not None and not reachable(motion.poses[0]):
                results.append(None)
                continue
            results.append(execute(env, motion, spec))
        return results
    finally:
        env.close()


def motion_score(f_t: np.ndarray) -> float:
    """A motion's feasibility score: the :data:`SCORE_QUANTILE` quantile of its f_t (T,)."""
    return float(np.quantile(f_t, SCORE_QUANTILE))


def ground_truth_figures(
    models: DynamicsModels,
    motions: Sequence[CandidateMotion],
    executions: Sequence[Execution | None],
    pose_noise: float = 0.0,
    seed: int = 0,
) -> dict:
    """Score the executed ``motions`` with ``models`` at ``pose_noise`` (m; the same noise on
    the poses, seeded by ``seed``) and compare with the env's verdicts.

    Returns per kind: motions, followed, the median score of the followed and of the others,
    ``auroc`` (the kind's motions the robot could not do against every followed motion) and
    ``auroc_within`` (against the kind's own followed ones, where both exist); and ``auroc``
    over all kinds. Motions the robot could not start at are left out (``unstartable``).
    """
    scorer = models.at_pose_noise(pose_noise)
    kept = [(m, e) for m, e in zip(motions, executions, strict=True) if e is not None]
    sequences = noisy_poses([m.poses for m, _ in kept], pose_noise, seed)
    scores = np.array([motion_score(r.f_t) for r in scorer.feasibility_many(sequences)])
    kinds = np.array([m.kind for m, _ in kept])
    followed = np.array([e.followed for _, e in kept], dtype=bool)
    figures: dict = {"pose_noise": pose_noise, "unstartable": len(motions) - len(kept)}
    for kind in dict.fromkeys(m.kind for m in motions):
        mine = kinds == kind
        bad = scores[mine & ~followed]
        good_own = scores[mine & followed]
        figures[kind] = {
            "motions": int(mine.sum()),
            "followed": int((mine & followed).sum()),
            "median_score_followed": float(np.median(good_own)) if len(good_own) else None,
            "median_score_not_followed": float(np.median(bad)) if len(bad) else None,
            "auroc": auroc(scores[followed], bad) if len(bad) and followed.any() else None,
            "auroc_within": auroc(good_own, bad) if len(bad) and len(good_own) else None,
        }
    figures["auroc"] = (
        auroc(scores[followed], scores[~followed]) if followed.any() and (~followed).any() else None
    )
    return figures
