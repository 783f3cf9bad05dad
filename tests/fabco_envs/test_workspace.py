"""One definition of the task workspace: the env's rule and the estimators' term agree."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from fabco_envs.tasks import task_ids, task_spec
from fabco_envs.workspace import outside_workspace, workspace_excess


@pytest.mark.parametrize("env_id", task_ids())
def test_the_env_and_the_excess_agree_on_every_position(env_id: str) -> None:
    low, high = task_spec(env_id).workspace
    rng = np.random.default_rng(0)
    positions = rng.uniform(low - 0.05, high + 0.05, (2000, 3))
    env = gym.make(env_id)
    try:
        outside = np.array([env.unwrapped.outside_workspace(p.tolist()) for p in positions])
    finally:
        env.close()
    excess = workspace_excess(positions, low, high)
    np.testing.assert_array_equal(outside, np.any(excess > 0, axis=1))
    assert outside.any() and not outside.all()


def test_the_floor_is_the_table_not_a_bound() -> None:
    low, high = np.zeros(3), np.ones(3)
    below = np.array([0.5, 0.5, -0.01])
    assert not outside_workspace(below, low, high)
    np.testing.assert_array_equal(workspace_excess(below, low, high), 0.0)
    above = np.array([1.02, 0.5, 1.03])
    np.testing.assert_allclose(workspace_excess(above, low, high), [0.02, 0.0, 0.03])
