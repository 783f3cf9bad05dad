"""Roll a trained :class:`ChunkingPolicy` out on the simulated robot and score it.

:func:`evaluate_policy` runs episodes of the task env in robot mode (the robot limits the
policy was trained with, the env's own time limit), one ``policy.reset()`` per episode, and
writes ``eval_info.json`` in the spirit of ``lerobot-eval``'s: ``per_episode`` (one entry per
rollout) and ``aggregated`` (``pc_success`` is LeRobot's name: the success rate in percent).
Each episode entry holds ``episode_ix``, ``seed`` (the env's reset seed), ``success``,
``failure`` (``None`` or the first reason that applies, in the order of
:data:`FAILURE_REASONS`), ``length`` (control steps), ``sum_reward`` and ``hausdorff``: the
exact symmetric Hausdorff distance (m) between the executed tip path and the demonstrated
positions (``None`` without demonstrations). Figures of the executed paths (x-z and x-y
views, with the workspace box, the obstacle and the demonstrations) are saved beside it
(:mod:`fabco_policies.rollout_plots`).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from fabco_envs.metrics import hausdorff_distance
from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_policies.policy import ChunkingPolicy
from fabco_policies.rollout_plots import plot_rollouts

EVAL_INFO = "eval_info.json"
PATHS_FIGURE = "paths.png"
EPISODE_FIGURES = "episodes"
"""Subfolder of the output folder with one path figure per episode."""
FAILURE_REASONS = ("workspace_violation", "obstacle_contact", "hausdorff", "timeout")
"""Why an episode failed: left the workspace, touched the obstacle, five laps done but the
path too far from the demonstrations (circle), or the time limit ran out."""


@dataclass(frozen=True)
class EvaluationConfig:
    """How a policy is evaluated: the one home of these defaults (``evaluate_policy_dir``
    and ``eval.py`` read them from here)."""

    episodes: int = field(default=10, metadata={"help": "evaluation rollouts"})
    seed: int = field(default=0, metadata={"help": "episode i resets with seed + i"})


def check_policy_fits(policy: ChunkingPolicy, spec: TaskSpec) -> None:
    """Raise ``ValueError`` unless ``policy`` was trained for the task at its env's rate."""
    fps = spec.fps
    problems = []
    if policy.task != spec.env_id:
        problems.append(f"it was trained for task {policy.task!r}, not {spec.env_id!r}")
    if abs(policy.fps - fps) > 1e-9:
        problems.append(f"it runs at {policy.fps:g} Hz, the env at {fps:g} Hz")
    if problems:
        raise ValueError("this policy does not fit the env: " + "; ".join(problems))


def _failure(info: dict[str, Any], truncated: bool) -> str | None:
    if info["is_success"]:
        return None
    if info.get("workspace_violation"):
        return "workspace_violation"
    if info.get("obstacle_contact"):
        return "obstacle_contact"
    if "hausdorff" in info and not truncated:
        return "hausdorff"
    return "timeout"


def evaluate_policy(
    policy: ChunkingPolicy,
    env_id: TaskSpec | str,
    episodes: int = EvaluationConfig.episodes,
    *,
    seed: int = EvaluationConfig.seed,
    reference_paths: list[np.ndarray] | None = None,
    output_dir: str | Path | None = None,
    progress: bool = False,
    start_noise: float | None = None,
    start_poses: np.ndarray | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Roll ``policy`` out for ``episodes`` episodes of ``env_id`` on the simulated robot.

    Args:
        policy: the trained policy; its ``task`` and ``fps`` must be the env's.
        env_id: the task env (robot mode, with the policy's ``robot_limits``).
        episodes: number of rollouts (>= 1); episode i resets the env with seed ``seed + i``
            (the start pose noise).
        reference_paths: the demonstrated tip positions, one (N, 3) array per demonstration
            (m); the circle env judges success by the Hausdorff distance to them (to the drawn
            circle when None), and every episode's ``hausdorff`` is measured against them.
        output_dir: where ``eval_info.json``, ``paths.png`` and ``episodes/*.png`` go
            (nothing is written when None).
        progress: a tqdm bar over the episodes.
        start_noise: half-width (m, rad) of the uniform noise on each component of the start
            pose (the env's ``reset_noise_scale``; None: the env's default, 2 mm / 2 mrad).
        start_poses: (episodes, 6) poses (m, rad) to start episode i at (the env's
            ``initial_pose`` reset option, no start noise); None: the env's own start.
        figures: with ``output_dir``, also draw ``paths.png`` and ``episodes/*.png``.

    Returns:
        the ``eval_info`` dict (see the module docstring), with the executed tip paths
        under ``"paths"`` ((T+1, 3) arrays; not written to JSON).

    Raises:
        ValueError: another task or rate than the env's, or ``episodes`` < 1.
    """
    spec = task_spec(env_id)
    check_policy_fits(policy, spec)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if start_poses is not None:
        start_poses = np.asarray(start_poses, dtype=float)
        if start_poses.shape != (episodes, 6):
            raise ValueError(
                f"start_poses must have shape ({episodes}, 6), got {start_poses.shape}"
            )
    references = None
    if reference_paths is not None:
        references = [np.asarray(p, dtype=float)[:, :3] for p in reference_paths]
        if not references:
            raise ValueError("reference_paths is empty; pass None for no demonstrations")
    make_kwargs: dict[str, Any] = {"mode": "robot"}
    if start_noise is not None:
        make_kwargs["reset_noise_scale"] = start_noise
    if policy.robot_limits is not None:
        make_kwargs["robot_limits"] = RobotLimits.from_dict(policy.robot_limits)
    if (kwarg := spec.reference_paths_kwarg) is not None:
        make_kwargs[kwarg] = references
    env = gym.make(spec.env_id, **make_kwargs)
    all_references = None if references is None else np.concatenate(references)

    per_episode: list[dict[str, Any]] = []
    paths: list[np.ndarray] = []
    start = time.perf_counter()
    try:
        for ix in tqdm(range(episodes), desc="eval", unit="episode", disable=not progress):
            options = None if start_poses is None else {"initial_pose": start_poses[ix]}
            obs, info = env.reset(seed=seed + ix, options=options)
            policy.reset()
            path = [env.unwrapped.pose[:3]]
            reward_sum, terminated, truncated = 0.0, False, False
            while not (terminated or truncated):
                obs, reward, terminated, truncated, info = env.step(policy.select_action(obs))
                path.append(env.unwrapped.pose[:3])
                reward_sum += float(reward)
            tip = np.array(path)
            paths.append(tip)
            per_episode.append(
                {
                    "episode_ix": ix,
                    "seed": seed + ix,
                    "success": bool(info["is_success"]),
                    "failure": _failure(info, truncated),
                    "length": len(tip) - 1,
                    "sum_reward": reward_sum,
                    "hausdorff": None
                    if all_references is None
                    else hausdorff_distance(tip, all_references),
                }
            )
    finally:
        env.close()
    eval_s = time.perf_counter() - start

    distances = [e["hausdorff"] for e in per_episode if e["hausdorff"] is not None]
    result: dict[str, Any] = {
        "task": spec.env_id,
        "seed": seed,
        "per_episode": per_episode,
        "aggregated": {
            "pc_success": 100.0 * float(np.mean([e["success"] for e in per_episode])),
            "mean_hausdorff": float(np.mean(distances)) if distances else None,
            "mean_length": float(np.mean([e["length"] for e in per_episode])),
            "failures": {r: sum(e["failure"] == r for e in per_episode) for r in FAILURE_REASONS},
            "eval_s": eval_s,
            "eval_ep_s": eval_s / episodes,
        },
    }
    if output_dir is not None:
        output_dir = Path(output_dir)
        output_dir.mkdir(parents=True, exist_ok=True)
        (output_dir / EVAL_INFO).write_text(json.dumps(result, indent=2))
    if output_dir is not None and figures:
        successes = [e["success"] for e in per_episode]
        plot_rollouts(
            spec,
            paths,
            successes,
            output_dir / PATHS_FIGURE,
            references=references,
            title=f"{spec.env_id}: {result['aggregated']['pc_success']:.0f} % success",
        )
        for ix, (tip, ok) in enumerate(zip(paths, successes, strict=True)):
            failure = per_episode[ix]["failure"]
            plot_rollouts(
                spec,
                [tip],
                [ok],
                output_dir / EPISODE_FIGURES / f"episode_{ix:03d}.png",
                references=references,
                title=f"{spec.env_id} episode {ix}: {'success' if ok else failure}",
            )
    result["paths"] = paths
    return result
