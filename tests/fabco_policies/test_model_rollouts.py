"""Model-based rollouts: batched ensembling, shapes, determinism, a hand-computed case, the
failure flags, start-pose suggestions, and the agreement table."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fabco_envs.peg_insertion import PegInsertionEnv
from fabco_envs.start_poses import check_start_poses, sample_start_poses
from fabco_envs.tasks import task_spec
from fabco_policies.ensembling import BatchTemporalEnsembler, TemporalEnsembler
from fabco_policies.model_rollouts import (
    FLAGS,
    agreement,
    check_models_fit,
    confusion_table,
    model_rollouts,
    predict_paths,
)
from fabco_policies.policy import ChunkingPolicy
from fabco_policies.start_suggestions import spread_by_risk, suggest_starts

from support.models import (
    constant_step_models,
    random_policy,
)

PEG = "fabco/PegInsertion-v0"
CIRCLE = "fabco/CircleTracing-v0"


def test_a_policy_with_a_direction_of_travel_sees_its_predicted_motion() -> None:
    """The batched model rollout gives a direction-of-travel policy the poses it predicted
    before each step, as select_action does on the robot."""
    torch.manual_seed(0)
    policy = ChunkingPolicy(k=4, hidden=16, task=PEG, history=3).eval()
    models = constant_step_models(PEG, np.array([-0.004, 0.0, 0.003, 0.0, 0.0, 0.0]))
    start = PegInsertionEnv.initial_pose + np.array([[0.0] * 6, [0.01, 0.0, 0.02, 0, 0, 0]])
    poses, actions = predict_paths(policy, models, start, 10)
    for path, executed in zip(poses, actions, strict=True):
        policy.reset()
        one_by_one = [policy.select_action(p.astype(np.float32)) for p in path[:-1]]
        np.testing.assert_allclose(executed, one_by_one, rtol=1e-4, atol=1e-5)


def test_batch_ensembler_matches_one_ensembler_per_row() -> None:
    rng = np.random.default_rng(0)
    chunks = rng.normal(size=(12, 5, 8, 6))  # steps, batch, k, action
    for newest_first in (True, False):
        batch = BatchTemporalEnsembler(5, 8, 6, newest_first)
        singles = [TemporalEnsembler(8, 6, newest_first) for _ in range(5)]
        for step in chunks:
            together = batch.update(step)
            apart = np.stack([e.update(c) for e, c in zip(singles, step, strict=True)])
            np.testing.assert_allclose(together, apart, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="expected shape"):
        BatchTemporalEnsembler(5, 8, 6).update(np.zeros((4, 8, 6)))


def test_shapes_and_determinism() -> None:
    models = constant_step_models(PEG, np.zeros(6))
    policy = random_policy(PEG)
    starts = np.tile(task_spec(PEG).env_class.initial_pose, (3, 1)) + [[0, 0, 0.05, 0, 0, 0]]
    a = model_rollouts(policy, models, starts, steps=20)
    b = model_rollouts(policy, models, starts, steps=20)
    assert a.poses.shape == (3, 21, 6) and a.actions.shape == (3, 20, 6)
    assert a.f_t.shape == (3, 20) and a.length.shape == (3,) and a.drift.shape == (3,)
    assert set(a.flags) == set(FLAGS) and all(f.shape == (3,) for f in a.flags.values())
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.actions, b.actions)
    for flag in FLAGS:
        np.testing.assert_array_equal(a.flags[flag], b.flags[flag])


def test_a_hand_computed_rollout() -> None:
    """FDM step +4 mm in x per step from x = 0.2 m: the path is start + t * step, it leaves
    the peg workspace (x > 0.25 m) at step 13 and the observation volume (x > 0.75 m) after
    step 137, where the judged path ends; the still rollout stays put and only misses the
    goal."""
    step = np.array([0.004, 0, 0, 0, 0, 0])
    models = constant_step_models(PEG, step)
    policy = random_policy(PEG)
    starts = np.array([[0.2, 0.0, 0.1, 0.0, 0.0, 0.0]])
    result = model_rollouts(policy, models, starts, steps=200)
    expected = starts[0] + np.arange(201)[:, None] * step
    np.testing.assert_allclose(result.poses[0], expected, atol=1e-6)
    assert result.length[0] == 137  # x_137 = 0.748 m, x_138 = 0.752 m lies outside
    assert result.reasons(0) == ["workspace", "no_goal", "low_feasibility"]
    # Inside the workspace (x <= 0.25 m) the constant step is feasible: f_t is low from the
    # step whose next pose leaves it (x_13 = 0.252 m: exp(-2 mm / sigma_reach) < 0.4) on.
    f = result.f_t[0, : result.length[0]]
    assert np.all(f[1:12] > 0.7) and np.all(f[12:] < 0.4) and np.all(f[20:] < 0.01)

    still = model_rollouts(policy, constant_step_models(PEG, np.zeros(6)), starts, steps=50)
    np.testing.assert_allclose(still.poses[0], np.repeat(starts, 51, axis=0), atol=1e-9)
    assert still.reasons(0) == ["no_goal"]
    assert still.predicted_failure.tolist() == [True]


def test_drift_is_measured_against_the_demonstrations() -> None:
    """A path moving away from the demonstrations drifts; one moving along them does not,
    nor does a start that is merely far from them."""
    models = constant_step_models(PEG, np.array([0.0, 0.001, 0, 0, 0, 0]))
    policy = random_policy(PEG)
    starts = np.array([[0.1, 0.0, 0.1, 0, 0, 0]])
    along = [np.column_stack([np.full(60, 0.1), np.linspace(0, 0.06, 60), np.full(60, 0.1)])]
    away = [np.array([[0.1, 0.0, 0.1]])]
    far = [np.array([[-0.2, 0.0, 0.1]])]
    assert not model_rollouts(policy, models, starts, reference_paths=along, steps=50).flags[
        "drift"
    ][0]
    drifting = model_rollouts(policy, models, starts, reference_paths=away, steps=50)
    assert drifting.flags["drift"][0] and drifting.drift[0] == pytest.approx(0.05, abs=1e-6)
    still = constant_step_models(PEG, np.zeros(6))
    assert not model_rollouts(policy, still, starts, reference_paths=far, steps=10).flags["drift"][
        0
    ]


def test_executed_actions_go_through_the_robot_rate_limiter() -> None:
    """The policy's actions are ensembled and clipped as on the robot; with an
    ``executed``-twist FDM the limiter's acceleration cap shapes what the FDM sees."""
    models = constant_step_models(PEG, np.zeros(6))
    policy = random_policy(PEG)
    with torch.no_grad():
        policy.action_mean.copy_(torch.tensor([10.0, 0, 0, 0, 0, 0]))  # far past the bounds
        policy.action_std.fill_(1e-6)
    _, actions = predict_paths(policy, models, np.zeros((2, 6)) + [0, 0, 0.1, 0, 0, 0], 5)
    np.testing.assert_allclose(actions[:, :, 0], 4 * 0.25, rtol=1e-6)  # 4x the speed limit


def test_policy_and_models_of_different_tasks_are_refused() -> None:
    with pytest.raises(ValueError, match="policy is for 'fabco/CircleTracing-v0'"):
        check_models_fit(random_policy(CIRCLE), constant_step_models(PEG, np.zeros(6)))
    with pytest.raises(ValueError, match="start_poses must have shape"):
        predict_paths(random_policy(PEG), constant_step_models(PEG, np.zeros(6)), np.zeros(6), 3)


def test_agreement_and_confusion_table() -> None:
    fail = np.array([True, True, False, False, True])
    ok = np.array([False, True, True, False, False])
    result = agreement(fail, ok)
    assert result["n"] == 5 and result["agreement"] == pytest.approx(3 / 5)
    assert result["model fail / env fail"] == 2 and result["model fail / env success"] == 1
    assert result["model success / env fail"] == 1 and result["model success / env success"] == 1
    assert "agreement 60.0% over 5 start poses" in confusion_table(result)


def test_spread_by_risk_takes_the_riskiest_far_enough_apart() -> None:
    positions = np.array([[0, 0, 0], [0.001, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], dtype=float)
    risk = np.array([5.0, 4.9, 1.0, 3.0])
    assert spread_by_risk(positions, risk, 2, 0.03).tolist() == [0, 3]
    assert spread_by_risk(positions, risk, 4, 0.03).tolist() == [0, 3, 2, 1]


def test_suggested_starts_lie_in_the_start_region_failures_first() -> None:
    models = constant_step_models(PEG, np.array([0.002, 0, 0, 0, 0, 0]))
    found = suggest_starts(random_policy(PEG), models, None, count=4, candidates=16, seed=3)
    low, high = task_spec(PEG).start_box
    assert found.poses.shape == (4, 6)
    assert np.all((found.poses[:, :3] >= low) & (found.poses[:, :3] <= high))
    assert found.risk[0] == found.rollouts.risk.max()
    with pytest.raises(ValueError, match="must not exceed candidates"):
        suggest_starts(random_policy(PEG), models, None, count=5, candidates=4)


@pytest.mark.parametrize("task", ["fabco/PegInsertionArm-v0", "fabco/CircleTracingArm-v0"])
def test_the_arm_tasks_are_rolled_out_and_judged_unchanged(task: str) -> None:
    """Nothing branches on the task: the arm's reach check and its demonstration mode judge
    the predicted paths (a still rollout only misses the goal)."""
    starts = check_start_poses(task, sample_start_poses(task, 2, seed=0))
    result = model_rollouts(
        random_policy(task), constant_step_models(task, np.zeros(6)), starts, steps=10
    )
    assert result.poses.shape == (2, 11, 6)
    assert [result.reasons(i) for i in range(2)] == [["no_goal"], ["no_goal"]]
