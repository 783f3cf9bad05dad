"""Scripted demonstrations: the tasks' hand-made feasible paths with seeded variation.

A stand-in for a careful demonstrator who always moves within the robot's limits: each
demonstration is the task's feasible reference with parameters drawn per demonstration
(the task spec's ``scripted_poses``, e.g. :func:`fabco_envs.peg_insertion.scripted_poses`:
peg speed ~ U(0.10, 0.16) m/s and clearance ~ U(0.17, 0.21) m; circle speed
~ U(0.12, 0.18) m/s), sampled at the control rate, plus sub-millimetre white noise on the
positions (motion-capture noise).

The orientation stays exactly the reference's (0): an orientation wobble makes pose-only
policies worse (their angular actions are not corrective, so the robot's angles drift out of
the demonstrated range).

Demonstration ``index`` of ``seed`` is drawn from ``numpy.random.default_rng((seed, index))``,
so one demonstration can be generated without the ones before it.
"""

from __future__ import annotations

import numpy as np

from fabco_envs.tasks import TaskSpec, task_spec

POSITION_NOISE = 0.0003
"""Standard deviation of the white noise on every position component (m)."""


def scripted_demonstration(
    env_id: TaskSpec | str, index: int, seed: int = 0, fps: float = 20.0
) -> np.ndarray:
    """Demonstration ``index`` of ``seed`` for ``env_id`` as poses (T, 6) in m/rad at ``fps``."""
    if index < 0:
        raise ValueError(f"index must be >= 0, got {index}")
    spec = task_spec(env_id)
    rng = np.random.default_rng((seed, index))
    poses = spec.scripted_poses(rng, fps)
    poses[:, :3] += rng.normal(0.0, POSITION_NOISE, (len(poses), 3))
    poses[:, 2] = np.maximum(poses[:, 2], 0.0)  # never below the table
    return poses


def scripted_demonstrations(
    env_id: TaskSpec | str, n: int, seed: int = 0, fps: float = 20.0
) -> list[np.ndarray]:
    """Demonstrations 0 … n-1 of ``seed`` (see :func:`scripted_demonstration`), each (T, 6)."""
    spec = task_spec(env_id)
    return [scripted_demonstration(spec, i, seed, fps) for i in range(n)]
