"""Held-out test motions and their figures, shared by the v0 and the arm evaluations."""

from __future__ import annotations

import numpy as np
from scipy.stats import mannwhitneyu

from fabco_envs.tracking import minimum_jerk
from fabco_feasibility.scores import (
    haptic_pwm,
    wrap_angle,
)

EXCURSION = 0.05
"""How far (m) the excursion goes past the workspace."""


def overspeed_replay(poses: np.ndarray, speed: float, dt: float) -> np.ndarray:
    """The path of ``poses`` (T, 6) re-timed to move at ``speed`` (m/s) throughout.

    Positions are resampled by arc length every ``speed * dt``; orientations follow the
    arc length (unwrapped, then re-wrapped). Returns (T', 6); T' >= 2 unless the path has
    no length.
    """
    positions = poses[:, :3]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(arc) > 1e-9])
    arc, path = arc[keep], poses[keep]
    if arc[-1] <= speed * dt:
        return np.zeros((0, 6))
    samples = np.arange(0.0, arc[-1], speed * dt)
    angles = np.unwrap(path[:, 3:], axis=0)
    out = np.column_stack(
        [np.interp(samples, arc, path[:, i]) for i in range(3)]
        + [np.interp(samples, arc, angles[:, i]) for i in range(3)]
    )
    out[:, 3:] = wrap_angle(out[:, 3:])
    return out


def excursion_path(
    poses: np.ndarray,
    workspace_low: np.ndarray,
    workspace_high: np.ndarray,
    rng: np.random.Generator,
    dt: float,
    speed: float = 0.1,
    hold: float = 0.5,
) -> np.ndarray:
    """``poses`` (T, 6) with a detour from a random step out to ``EXCURSION`` beyond a random
    workspace face (not the table) and back, at about ``speed`` (m/s) with a ``hold`` (s)."""
    start = int(rng.integers(len(poses)))
    origin = poses[start]
    face = int(rng.integers(5))  # x-, x+, y-, y+, z+
    axis, side = (face // 2, face % 2) if face < 4 else (2, 1)
    target = origin.copy()
    target[axis] = (workspace_high[axis] if side else workspace_low[axis]) + (
        EXCURSION if side else -EXCURSION
    )
    distance = abs(target[axis] - origin[axis])
    # Minimum-jerk peak speed is 1.875x its mean: time the move by the peak.
    steps = max(3, int(np.ceil(1.875 * distance / (speed * dt))))
    s = minimum_jerk(np.linspace(0.0, 1.0, steps))[:, None]
    out_leg = origin + s * (target - origin)
    held = np.repeat(target[None], max(1, int(hold / dt)), axis=0)
    return np.vstack([poses[:start], out_leg, held, out_leg[::-1], poses[start + 1 :]])


def auroc(feasible: np.ndarray, infeasible: np.ndarray) -> float:
    """P(f_t of a feasible step > f_t of an infeasible step), ties counted half."""
    statistic = mannwhitneyu(feasible, infeasible, alternative="greater").statistic
    return float(statistic / (len(feasible) * len(infeasible)))


def step_summary(f_t: np.ndarray, kappa: float, tau: float) -> dict[str, float]:
    """Steps, median f_t, share at weight 1 (``f_t >= kappa``) and share vibrating (haptic
    PWM > 0 at ``tau``) of step feasibilities (T,)."""
    return {
        "steps": int(len(f_t)),
        "median_f": float(np.median(f_t)),
        "weight_one_share": float(np.mean(f_t >= kappa)),
        "vibration_share": float(np.mean(haptic_pwm(f_t, tau) > 0)),
    }
