"""Active robot-data collection: record next the references the models disagree on.

Robot data are the costly part of FABCO (every reference is the robot moving). Instead of
random references, the next ones are chosen where an ensemble of dynamics models, trained on
what has been recorded so far, disagrees: for every candidate reference (a random reference
of :func:`fabco_envs.tracking.random_reference`, drawn but not yet run on the robot) the
members replay its poses (IDM -> FDM) and the candidate's score is the mean over its steps
of ``max_d std_m(p~_{t+1,d}^m) / sigma_{f,d}`` (the spread across members m, on each
component's feasibility scale). The highest-scoring candidates are recorded, and the loop
repeats at the next data size.

A candidate is the reference episode ``i`` of :func:`fabco_envs.robot_episodes.episode_rng`
``(seed, i)``: scoring draws its reference exactly as recording it will, so the robot runs
the reference that was scored.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import train_dynamics
from fabco_envs.robot import RobotLimits
from fabco_envs.robot_episodes import RobotEpisode, episode_rng, make_robot_env, track_episode
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_envs.tracking import random_reference


@dataclass
class ActiveRound:
    """The episodes recorded after one round (oldest first) and their candidate indices."""

    indices: list[int]
    episodes: list[RobotEpisode]
    models: DynamicsModels


def reference_poses(task: TaskSpec | str, seed: int, index: int) -> np.ndarray:
    """The poses (T, 6) of candidate reference ``index``, sampled at the task's rate: the
    reference :func:`fabco_envs.robot_episodes.track_episode` draws first from the same generator
    (the robot env's default limits)."""
    spec = task_spec(task)
    low, high = spec.workspace
    reference = random_reference(low, high, episode_rng(seed, index), limits=RobotLimits())
    return reference.sample(spec.fps)


def disagreement(ensemble: Sequence[DynamicsModels], poses: np.ndarray) -> float:
    """Mean over the steps of ``poses`` (T, 6) of ``max_d std_m(p~_{t+1,d}) / sigma_{f,d}``."""
    predicted = np.stack([m.replay(poses) for m in ensemble])
    spread = predicted.std(axis=0) / np.mean([m.sigma_f for m in ensemble], axis=0)
    return float(spread.max(axis=1).mean())


def active_robot_data(
    task: TaskSpec | str,
    sizes: Sequence[int],
    *,
    pool: int,
    ensemble: int = 3,
    epochs: int = 40,
    seed: int = 0,
) -> list[ActiveRound]:
    """Record robot data actively up to each of ``sizes`` (increasing; the first size is
    recorded as the first candidates, at random); return one :class:`ActiveRound` per size,
    with the models (seed 0, as passive training) trained on that round's episodes.

    ``pool``: candidates ``0 .. pool - 1``; ``ensemble``: members (seeds 0 ..) whose
    disagreement picks the next candidates.
    """
    sizes = list(sizes)
    if sorted(sizes) != sizes or sizes[0] < 3 or sizes[-1] > pool:
        raise ValueError(f"sizes must increase from >= 3 up to the pool ({pool}), got {sizes}")
    spec = task_spec(task)
    env = make_robot_env(spec)
    chosen = list(range(sizes[0]))
    episodes = [track_episode(env, episode_rng(seed, i)) for i in chosen]
    rounds: list[ActiveRound] = []
    candidates: dict[int, np.ndarray] = {}
    try:
        for position, size in enumerate(sizes):
            members = [
                train_dynamics(episodes, spec, epochs=epochs, seed=s, progress=False).models
                for s in range(ensemble if position + 1 < len(sizes) else 1)
            ]
            rounds.append(ActiveRound(list(chosen), list(episodes), members[0]))
            if position + 1 == len(sizes):
                break
            scores = {}
            for index in range(pool):
                if index in chosen:
                    continue
                if index not in candidates:
                    candidates[index] = reference_poses(spec, seed, index)
                scores[index] = disagreement(members, candidates[index])
            picked = sorted(scores, key=scores.__getitem__, reverse=True)[
                : sizes[position + 1] - size
            ]
            for index in picked:
                chosen.append(index)
                episodes.append(track_episode(env, episode_rng(seed, index)))
    finally:
        env.close()
    return rounds
