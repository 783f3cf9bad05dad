"""Unit and range sanity of poses ``[x, y, z, roll, pitch, yaw]`` (m, rad) wherever they enter.

Poses come from replay files, live motion capture and callers of the feasibility estimator.
A pose in the wrong units is still six finite numbers, so without these checks it flows
through and is scored, recorded or trained on as if it were right. The checks name the likely
unit mistake:

- a position farther than :data:`MAX_POSITION_M` (5 m) from the world origin: no FABCO robot
  reaches that far (the reachable boxes are about ±0.3 m) and no lab is that large — mm?
- an angle beyond ±2π: the convention is (-π, π] (motion capture may unwrap a turn or two of
  yaw, but a demonstration never turns that far) — degrees?
- a step faster than :data:`MAX_SPEED` (5 m/s, 30 rad/s): faster than a hand moves a tool,
  and faster than any robot here — mm, degrees, or the wrong rate?
- sample times that imply a rate outside :data:`RATE_RANGE_HZ` (1 Hz … 10 kHz): motion
  capture runs at 20–1000 Hz — time in ms (or µs)?
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from fabco_envs.robot import wrap_angle

MAX_POSITION_M = 5.0
"""Largest plausible distance (m) of a position coordinate from the world origin."""
MAX_ANGLE_RAD = 2 * math.pi
"""Largest plausible magnitude (rad) of an Euler angle (wrapped: π)."""
MAX_SPEED = (5.0, 30.0)
"""Fastest plausible motion of a hand-held tool or the robot: m/s and rad/s (norms)."""
RATE_RANGE_HZ = (1.0, 10_000.0)
"""Plausible sample rates (Hz) of recorded or streamed poses."""


def pose_unit_problems(poses: ArrayLike, fps: float | None = None) -> list[str]:
    """What makes ``poses`` (T, 6) implausible in m and rad: one line per kind of problem.

    :func:`pose_range_problems`, then (with ``fps`` in Hz, when the ranges are fine)
    :func:`pose_step_problem`.
    """
    problems = pose_range_problems(poses)
    if fps is not None and not problems and (step := pose_step_problem(poses, fps)):
        problems.append(step)
    return problems


def pose_range_problems(poses: ArrayLike) -> list[str]:
    """Positions beyond :data:`MAX_POSITION_M` (mm?) and angles beyond ±2π (degrees?) in
    ``poses`` (T, 6): a line for each, naming the first pose index."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 6)
    problems = []
    far = np.flatnonzero(np.abs(p[:, :3]).max(axis=1, initial=0.0) > MAX_POSITION_M)
    if far.size:
        i = int(far[0])
        problems.append(
            f"positions up to {np.abs(p[:, :3]).max():.4g} m (first at pose {i}: "
            f"{_fmt(p[i, :3])}), beyond {MAX_POSITION_M:g} m from the origin: in mm? "
            "(positions are in metres)"
        )
    turned = np.flatnonzero(np.abs(p[:, 3:]).max(axis=1, initial=0.0) > MAX_ANGLE_RAD)
    if turned.size:
        i = int(turned[0])
        problems.append(
            f"angles up to {np.abs(p[:, 3:]).max():.4g} rad (first at pose {i}: "
            f"{_fmt(p[i, 3:])}), beyond ±2π: in degrees? (angles are in radians)"
        )
    return problems


def pose_step_problem(poses: ArrayLike, fps: float) -> str | None:
    """A line when steps of ``poses`` (T, 6) at ``fps`` (Hz) are faster than :data:`MAX_SPEED`
    (angles wrapped), naming the first such step; else None."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 6)
    if len(p) < 2:
        return None
    step = np.diff(p, axis=0)
    step[:, 3:] = wrap_angle(step[:, 3:])
    linear = np.linalg.norm(step[:, :3], axis=1) * fps
    angular = np.linalg.norm(step[:, 3:], axis=1) * fps
    fast = np.flatnonzero((linear > MAX_SPEED[0]) | (angular > MAX_SPEED[1]))
    if not fast.size:
        return None
    i = int(fast[0])
    return (
        f"{fast.size} step(s) faster than {MAX_SPEED[0]:g} m/s or {MAX_SPEED[1]:g} rad/s at "
        f"{fps:g} Hz (first from pose {i} to {i + 1}: {linear[i]:.3g} m/s, {angular[i]:.3g} "
        "rad/s): positions in mm, angles in degrees, or the wrong rate?"
    )


def sample_rate_problem(t: ArrayLike) -> str | None:
    """A line naming the likely time-unit mistake when the timestamps ``t`` (N,) in seconds
    imply a median rate outside :data:`RATE_RANGE_HZ`, else None."""
    steps = np.diff(np.asarray(t, dtype=np.float64))
    if steps.size == 0 or not np.median(steps) > 0:
        return None
    rate = 1.0 / float(np.median(steps))
    low, high = RATE_RANGE_HZ
    if rate < low:
        return (
            f"timestamps imply {rate:.3g} Hz (median step {1 / rate:.4g} s), below {low:g} Hz: "
            "in ms? (t is in seconds)"
        )
    if rate > high:
        return (
            f"timestamps imply {rate:.3g} Hz (median step {1 / rate:.3g} s), above {high:g} Hz: "
            "t must be in seconds"
        )
    return None


def _fmt(values: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in values) + ")"
