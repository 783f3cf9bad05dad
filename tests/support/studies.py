"""The smallest study budgets that run every stage: for tests of the study runner."""

from __future__ import annotations

from fabco_study.config import StudyConfig

TINY_STUDY = StudyConfig(
    tasks=("peg",),
    subjects=3,
    demonstrations={"peg": 2},
    rollouts={"peg": 1},
    dynamics_episodes=12,
    dynamics_epochs=2,
    policy_epochs=2,
)
"""Peg insertion, three subjects (one per feedback condition), two demonstrations per
session, one rollout per policy, two epochs of every training."""
