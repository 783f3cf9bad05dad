"""Roll a policy out through the learned dynamics models, batched over start poses, and flag
the rollouts that are predicted to fail.

One step of a model rollout, for all N rollouts at once (the robot's loop, with the robot
replaced by the FDM):

1. the policy predicts a chunk from the pose, ``π(p_t) -> (N, k, 6)``, and the temporal
   ensembling of the robot's loop gives the action ``a_t`` (the same weights and order,
   :class:`fabco_policies.ensembling.BatchTemporalEnsembler`);
2. the action is clipped to the env's action bounds and, for models whose FDM takes the
   executed twist (``idm_target="executed"``), passed through the robot's rate limiter
   (:func:`fabco_envs.robot.clip_norm` on speed and acceleration, as the env does);
3. the FDM predicts the next pose, ``p_{t+1} = p_t + f_FDM(p_t, p_t - p_{t-1}, a_t)``.

The predicted paths are then judged (:data:`FLAGS`, any flag = predicted failure):

- ``workspace``, ``obstacle_contact``, ``no_goal``: the path is replayed kinematically
  through the task env in demonstration mode (no robot, poses placed as they are), which
  applies the task's own rules: leaving the workspace, touching the obstacle, and success
  (the peg inserted, five laps within the Hausdorff limit of the demonstrations, ...); so
  nothing here branches on the task. The path ends where that replay ends (success, or the
  env's time limit);
- ``low_feasibility``: the models' own feasibility of the predicted path
  (:meth:`DynamicsModels.feasibility`) stays below κ for ``low_feasibility_steps``
  consecutive steps somewhere (the run length γ of the training weights): the rollout
  leaves what the robot data covers, or asks for motion the robot cannot make;
- ``drift``: the tip gets farther than ``drift_limit`` from every demonstrated position and
  farther than it started (a start away from the demonstrations is not a drift by itself).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.spatial import cKDTree

from fabco_dynamics.models import DynamicsModels
from fabco_envs.robot import clip_norm, wrap_angle
from fabco_envs.task_env import ACTION_BOUND_FACTOR
from fabco_envs.tasks import TaskSpec
from fabco_feasibility.scores import DEFAULT_GAMMA, DEFAULT_KAPPA
from fabco_policies.ensembling import BatchTemporalEnsembler
from fabco_policies.policy import ChunkingPolicy

FLAGS = ("workspace", "obstacle_contact", "no_goal", "low_feasibility", "drift")
"""Why a model rollout is predicted to fail (see the module docstring)."""


@dataclass(frozen=True)
class ModelRolloutConfig:
    """How model rollouts are judged: the one home of these defaults."""

    kappa: float = field(
        default=DEFAULT_KAPPA, metadata={"help": "feasibility below which a step counts as low"}
    )
    low_feasibility_steps: int = field(
        default=DEFAULT_GAMMA,
        metadata={"help": "consecutive low-feasibility steps that flag a rollout"},
    )
    drift_limit: float = field(
        default=0.03, metadata={"help": "distance (m) from the demonstrations that flags drift"}
    )


@dataclass(frozen=True)
class ModelRollouts:
    """N model rollouts of up to T steps.

    Attributes:
        poses: predicted poses (N, T + 1, 6), m and rad; row 0 the start poses.
        actions: the ensembled policy actions (N, T, 6), m/s and rad/s.
        length: steps of each judged path (N,): where the kinematic replay ended.
        f_t: feasibility of each judged step (N, T), NaN past ``length``.
        drift: largest distance (m) of the judged path from the demonstrations (N,), NaN
            without demonstrations.
        flags: per flag of :data:`FLAGS`, whether it applies (N,) bool.
        kappa: the threshold of a low-feasibility step.
    """

    poses: np.ndarray
    actions: np.ndarray
    length: np.ndarray
    f_t: np.ndarray
    drift: np.ndarray
    flags: dict[str, np.ndarray]
    kappa: float = DEFAULT_KAPPA

    @property
    def predicted_failure(self) -> np.ndarray:
        """Whether each rollout is predicted to fail (any flag), (N,) bool."""
        return np.any(np.stack([self.flags[f] for f in FLAGS]), axis=0)

    @property
    def risk(self) -> np.ndarray:
        """A failure score per rollout (N,): the number of flags, plus the share of low-
        feasibility steps (in [0, 1)) to order rollouts with as many flags."""
        count = np.sum(np.stack([self.flags[f] for f in FLAGS]), axis=0).astype(float)
        low = np.mean(self.f_t < self.kappa, axis=1, where=~np.isnan(self.f_t))
        return count + 0.99 * np.nan_to_num(low)

    def reasons(self, i: int) -> list[str]:
        """The flags of rollout ``i``."""
        return [f for f in FLAGS if self.flags[f][i]]


def check_models_fit(policy: ChunkingPolicy, models: DynamicsModels) -> None:
    """Raise ``ValueError`` unless ``policy`` and ``models`` are of one task and rate."""
    problems = []
    if policy.task != models.task:
        problems.append(
            f"the policy is for {policy.task!r}, the dynamics models for {models.task!r}"
        )
    if abs(policy.fps - models.fps) > 1e-9:
        problems.append(f"the policy runs at {policy.fps:g} Hz, the models at {models.fps:g} Hz")
    if problems:
        raise ValueError("the policy does not fit the dynamics models: " + "; ".join(problems))


def predict_paths(
    policy: ChunkingPolicy, models: DynamicsModels, start_poses: np.ndarray, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted poses (N, steps + 1, 6) and ensembled actions (N, steps, 6) of the policy
    started at ``start_poses`` (N, 6), at rest, with the FDM as the robot."""
    check_models_fit(policy, models)
    start = np.asarray(start_poses, dtype=float)
    if start.ndim != 2 or start.shape[1] != 6 or len(start) == 0:
        raise ValueError(f"start_poses must have shape (N, 6) with N >= 1, got {start.shape}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    n = len(start)
    limits, dt = models.robot_limits, models.dt
    speed = np.array([[limits.max_linear_speed], [limits.max_angular_speed]])
    accel = np.array([[limits.max_linear_accel], [limits.max_angular_accel]]) * dt
    bound = ACTION_BOUND_FACTOR * np.repeat(speed[:, 0], 3)
    executed = models.idm_target == "executed"
    ensembler = BatchTemporalEnsembler(n, policy.k, policy.action_dim, policy.newest_first)
    poses = np.empty((n, steps + 1, 6))
    actions = np.empty((n, steps, 6))
    poses[:, 0] = start
    previous, command = start.copy(), np.zeros((n, 2, 3))
    for t in range(steps):
        pose = poses[:, t]
        # A policy with a direction of travel sees the poses before (at rest before the start).
        past = poses[:, np.maximum(np.arange(t - policy.history, t), 0)] if policy.history else None
        action = np.clip(ensembler.update(policy.predict_chunk(pose, past)), -bound, bound)
        actions[:, t] = action
        if executed:
            target = clip_norm(action.reshape(n, 2, 3), speed)
            command = command + clip_norm(target - command, accel)
            action = command.reshape(n, 6)
        nxt = pose + models.forward_delta(previous, pose, action)
        nxt[:, 3:] = wrap_angle(nxt[:, 3:])
        previous = pose
        poses[:, t + 1] = nxt
    return poses, actions


def judge_paths(
    spec: TaskSpec, paths: np.ndarray, reference_paths: list[np.ndarray] | None = None
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Replay pose paths (N, T + 1, 6) kinematically through the task's demonstration mode;
    return the replayed length (N,) and the flags ``workspace``, ``obstacle_contact`` and
    ``no_goal`` (N,) bool. ``reference_paths``: the demonstrated (M, 3) positions the task
    may judge success against (its ``reference_paths_kwarg``)."""
    kwargs: dict[str, Any] = {"mode": "demonstration"}
    if spec.reference_paths_kwarg is not None and reference_paths is not None:
        kwargs[spec.reference_paths_kwarg] = [np.asarray(p)[:, :3] for p in reference_paths]
    env = gym.make(spec.env_id, **kwargs).unwrapped
    volume = env.action_space
    n, steps = len(paths), min(paths.shape[1] - 1, spec.max_episode_steps)
    length = np.zeros(n, dtype=int)
    flags = {name: np.zeros(n, dtype=bool) for name in FLAGS[:3]}
    try:
        for i, path in enumerate(paths):
            _, info = env.reset(options={"initial_pose": path[0]})
            left_volume = False
            for t in range(1, steps + 1):
                if np.any(path[t] < volume.low) or np.any(path[t] > volume.high):
                    left_volume = True  # far outside the workspace: the env cannot place it
                    break
                _, _, terminated, _, info = env.step(path[t])
                length[i] = t
                if terminated:
                    break
            flags["workspace"][i] = left_volume or bool(info.get("workspace_violation"))
            flags["obstacle_contact"][i] = bool(info.get("obstacle_contact", False))
            flags["no_goal"][i] = not info["is_success"]
    finally:
        env.close()
    return length, flags


def model_rollouts(
    policy: ChunkingPolicy,
    models: DynamicsModels,
    start_poses: np.ndarray,
    *,
    reference_paths: list[np.ndarray] | None = None,
    steps: int | None = None,
    config: ModelRolloutConfig | None = None,
) -> ModelRollouts:
    """Roll ``policy`` out through ``models`` from each of ``start_poses`` (N, 6) and judge
    the predicted paths (module docstring).

    Args:
        policy, models: of the same task and rate.
        start_poses: (N, 6), m and rad; the robot at rest there.
        reference_paths: the demonstrations' tip positions, one (M, 3) array each (m): the
            drift flag and the circle's success measure against them (None: no drift flag;
            the task's default reference).
        steps: rollout length (default: the task's time limit).
        config: the judging thresholds (default :class:`ModelRolloutConfig`).
    """
    config = config or ModelRolloutConfig()
    steps = models.spec.max_episode_steps if steps is None else int(steps)
    poses, actions = predict_paths(policy, models, start_poses, steps)
    length, flags = judge_paths(models.spec, poses, reference_paths)
    n = len(poses)
    f_t = np.full((n, steps), np.nan)
    low = np.zeros(n, dtype=bool)
    for i in range(n):
        judged = poses[i, : length[i] + 1]
        if length[i] == 0:
            continue
        f = models.feasibility(judged).f_t[:-1]  # drop the stop after the last pose
        f_t[i, : length[i]] = f
        low[i] = _longest_run(f < config.kappa) >= config.low_feasibility_steps
    flags["low_feasibility"] = low
    drift = np.full(n, np.nan)
    flags["drift"] = np.zeros(n, dtype=bool)
    if reference_paths is not None:
        tree = cKDTree(np.concatenate([np.asarray(p)[:, :3] for p in reference_paths]))
        distance, _ = tree.query(poses[:, :, :3].reshape(-1, 3))
        distance = distance.reshape(n, steps + 1)
        for i in range(n):
            drift[i] = distance[i, : length[i] + 1].max()
            flags["drift"][i] = drift[i] > max(config.drift_limit, distance[i, 0])
    return ModelRollouts(poses, actions, length, f_t, drift, flags, config.kappa)


def _longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in a 1-D bool array."""
    best = run = 0
    for value in mask:
        run = run + 1 if value else 0
        best = max(best, run)
    return best


def agreement(predicted_failure: np.ndarray, env_success: np.ndarray) -> dict[str, Any]:
    """How often the model verdict agrees with the env: ``agreement`` (share), and the
    confusion counts ``model fail / env fail``, ``model fail / env success``, ``model
    success / env fail``, ``model success / env success``, and ``n``."""
    fail = np.asarray(predicted_failure, dtype=bool)
    ok = np.asarray(env_success, dtype=bool)
    if fail.shape != ok.shape or fail.ndim != 1 or fail.size == 0:
        raise ValueError("predicted_failure and env_success must be equal-length 1-D arrays")
    return {
        "n": int(fail.size),
        "agreement": float(np.mean(fail != ok)),
        "model fail / env fail": int(np.sum(fail & ~ok)),
        "model fail / env success": int(np.sum(fail & ok)),
        "model success / env fail": int(np.sum(~fail & ~ok)),
        "model success / env success": int(np.sum(~fail & ok)),
    }


def confusion_table(result: dict[str, Any]) -> str:
    """A plain-text 2 x 2 table of :func:`agreement`'s counts (rows: the model's verdict)."""
    rows = [
        ("", "env: fail", "env: success"),
        ("model: fail", result["model fail / env fail"], result["model fail / env success"]),
        (
            "model: success",
            result["model success / env fail"],
            result["model success / env success"],
        ),
    ]
    width = max(len(str(c)) for row in rows for c in row)
    lines = ["  ".join(str(c).rjust(width) for c in row) for row in rows]
    lines.append(f"agreement {result['agreement']:.1%} over {result['n']} start poses")
    return "\n".join(lines)
