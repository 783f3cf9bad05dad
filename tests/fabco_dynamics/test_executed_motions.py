"""Executed-motion ground truth: the env decides what the robot could do, the estimator
scores the poses alone, and the two agree."""

from __future__ import annotations

import numpy as np
import pytest

from fabco_dynamics.executed_motions import (
    MOTION_KINDS,
    CandidateMotion,
    candidate_motions,
    execute,
    execute_all,
    ground_truth_figures,
)
from fabco_envs.robot_episodes import make_robot_env
from fabco_envs.tracking import minimum_jerk

PEG = "fabco/PegInsertion-v0"
START = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])


def _move(target: np.ndarray, peak: float, dt: float = 0.05) -> CandidateMotion:
    """Minimum-jerk from START to ``target`` (3,) at peak speed ``peak`` (m/s) and back."""
    distance = float(np.linalg.norm(target - START[:3]))
    s = minimum_jerk(np.linspace(0.0, 1.0, int(np.ceil(1.875 * distance / (peak * dt))) + 1))
    out = START + s[:, None] * np.append(target - START[:3], np.zeros(3))
    rest = np.repeat(START[None], 5, axis=0)
    return CandidateMotion("translation", np.vstack([rest, out, out[::-1], rest]))


def test_the_env_decides_what_the_robot_could_do() -> None:
    env = make_robot_env(PEG)
    try:
        target = np.array([0.2, 0.1, 0.15])
        slow, fast = execute(env, _move(target, 0.2)), execute(env, _move(target, 0.5))
        assert slow.followed and slow.position_error < 0.005
        assert not fast.followed and not fast.ended_early and fast.position_error > 0.02
        # Past the workspace's top the episode ends; just inside it the robot goes on.
        out = execute(env, _move(np.array([0.0, 0.0, 0.23 + 0.02]), 0.1))
        inside = execute(env, _move(np.array([0.0, 0.0, 0.23 - 0.01]), 0.1))
        assert out.ended_early and not out.followed
        assert inside.followed and not inside.ended_early
    finally:
        env.close()


def test_candidate_motions_are_seeded_and_straddle_the_limits() -> None:
    first = candidate_motions(PEG, 4, seed=3)
    again = candidate_motions(PEG, 4, seed=3)
    assert [m.kind for m in first] == [k for k in MOTION_KINDS for _ in range(4)]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.poses, b.poses)
    for motion in first:
        assert motion.poses.shape[1] == 6 and np.all(np.isfinite(motion.poses))
        np.testing.assert_array_equal(motion.poses[0], motion.poses[1])  # starts at rest
        np.testing.assert_array_equal(motion.poses[-1], motion.poses[-2])  # ends at rest
    with pytest.raises(ValueError, match="kind must be one of"):
        candidate_motions(PEG, 1, kinds=("teleport",))


def test_the_estimator_separates_what_the_env_lets_the_robot_do(peg_dynamics) -> None:
    models = peg_dynamics[0].models
    motions = candidate_motions(PEG, 8, seed=0)
    executions = execute_all(PEG, motions)
    for kind in MOTION_KINDS:  # every kind holds motions of both verdicts
        verdicts = {e.followed for m, e in zip(motions, executions, strict=True) if m.kind == kind}
        assert verdicts == {True, False}, kind
    for noise in (0.0, 3e-4):
        figures = ground_truth_figures(models, motions, executions, noise)
        assert figures["auroc"] >= 0.9, (noise, figures)
        for kind in MOTION_KINDS:
            entry = figures[kind]
            assert entry["median_score_followed"] > 0.7 > entry["median_score_not_followed"]
