"""Scripted demonstrations: the tasks' hand-made feasible paths with seeded variation.

A stand-in for a careful demonstrator who always moves within the robot's limits: each
demonstration is the task's ``feasible_reference`` (see :mod:`fabco_envs.peg_insertion` and
:mod:`fabco_envs.circle_tracing`) with parameters drawn per demonstration, sampled at the
control rate, plus sub-millimetre white noise on the positions (motion-capture noise).

- peg insertion: speed ~ U(0.10, 0.16) m/s, clearance height ~ U(0.17, 0.21) m, start pose
  shifted by ~ U(-2, 2) mm in x and y;
- circle tracing: speed ~ U(0.12, 0.18) m/s, five laps.

The orientation stays exactly the reference's (0): an orientation wobble was tried and
made pose-only policies worse (their angular actions are not corrective, the robot's angles
drift out of the demonstrated range).

Demonstration ``index`` of ``seed`` is drawn from ``numpy.random.default_rng((seed, index))``,
so one demonstration can be generated without the ones before it.
"""

from __future__ import annotations

import numpy as np

from fabco_envs import circle_tracing, peg_insertion
from fabco_envs.circle_tracing import LAPS_REQUIRED

PEG_SPEED = (0.10, 0.16)
"""Range of the peg path's mean speed (m/s); its PCHIP peaks at ~1.45x that, 0.23 m/s at most
(a mean of 0.18 m/s would peak at 0.26 m/s, past the 0.25 m/s limit)."""
PEG_CLEARANCE = (0.17, 0.21)
"""Range of the tip's height over the obstacle wall (m)."""
PEG_START_NOISE = 0.002
"""Half-width of the uniform start shift in x and y (m)."""
CIRCLE_SPEED = (0.12, 0.18)
"""Range of the tracing speed (m/s)."""
POSITION_NOISE = 0.0003
"""Standard deviation of the white noise on every position component (m)."""


def scripted_demonstration(env_id: str, index: int, seed: int = 0, fps: float = 20.0) -> np.ndarray:
    """Demonstration ``index`` of ``seed`` for ``env_id`` as poses (T, 6) in m/rad at ``fps``."""
    if index < 0:
        raise ValueError(f"index must be >= 0, got {index}")
    rng = np.random.default_rng((seed, index))
    if env_id == peg_insertion.PegInsertionEnv.task_id:
        reference = peg_insertion.feasible_reference(
            speed=rng.uniform(*PEG_SPEED), clearance_height=rng.uniform(*PEG_CLEARANCE)
        )
        start_shift = np.zeros(6)
        start_shift[:2] = rng.uniform(-PEG_START_NOISE, PEG_START_NOISE, 2)
        poses = reference.sample(fps)
        # The shift fades out before the peg leaves the vial's mouth (the first segment).
        fade = np.clip(1.0 - np.arange(len(poses)) / (0.4 * fps), 0.0, 1.0)
        poses = poses + fade[:, None] * start_shift
    elif env_id == circle_tracing.CircleTracingEnv.task_id:
        reference = circle_tracing.feasible_reference(
            speed=rng.uniform(*CIRCLE_SPEED), laps=LAPS_REQUIRED
        )
        poses = reference.sample(fps)
    else:
        raise ValueError(f"no scripted demonstrations for {env_id!r}")
    poses[:, :3] += rng.normal(0.0, POSITION_NOISE, (len(poses), 3))
    poses[:, 2] = np.maximum(poses[:, 2], 0.0)  # never below the table
    return poses


def scripted_demonstrations(
    env_id: str, n: int, seed: int = 0, fps: float = 20.0
) -> list[np.ndarray]:
    """Demonstrations 0 … n-1 of ``seed`` (see :func:`scripted_demonstration`), each (T, 6)."""
    return [scripted_demonstration(env_id, i, seed, fps) for i in range(n)]
