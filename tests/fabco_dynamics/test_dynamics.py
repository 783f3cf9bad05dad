"""Dynamics models and the feasibility estimator, trained at a small scale on real robot data.

The full-scale figures (200 references, 100 epochs) are in each ``report.json`` written by
``python train.py dynamics``; here the same bars are checked on a model trained in seconds,
with the documented thresholds (``docs/estimator.md``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from fabco_demonstrators.families import FAMILIES, JITTER, family
from fabco_dynamics.evaluation import evaluate_feasibility
from fabco_dynamics.held_out import excursion_path, overspeed_replay
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.online import OnlineFeasibility
from fabco_dynamics.training import noisy_poses, paper_sigma_f, train_dynamics
from fabco_envs import PegInsertionEnv, RobotLimits
from fabco_envs.robot_episodes import robot_data_episodes
from fabco_feasibility.scores import pose_difference

TASK = "fabco/PegInsertion-v0"


@pytest.fixture(scope="module")
def trained(peg_dynamics):
    result, episodes = peg_dynamics
    test = [episodes[i] for i in result.split.test]
    calibration = [episodes[i] for i in result.split.calibration]
    return result.models, test, calibration


@pytest.fixture(scope="module")
def figures(trained):
    models, test, _ = trained
    return evaluate_feasibility(models, test, seed=0)


def test_feasible_robot_motion_scores_high(figures) -> None:
    feasible = figures["feasible"]
    assert feasible["median_f"] >= 0.9
    assert feasible["weight_one_share"] >= 0.95
    assert feasible["vibration_share"] <= 0.05


def test_twice_the_speed_limit_scores_low(figures) -> None:
    overspeed = figures["overspeed_2x"]
    assert overspeed["median_f"] <= 0.5
    assert overspeed["weight_one_share"] <= 0.1
    assert overspeed["vibration_share"] >= 0.9


def test_excursion_past_reach_scores_low(figures) -> None:
    excursion = figures["excursion_50mm"]
    assert excursion["median_f"] <= 0.5
    assert excursion["weight_one_share"] <= 0.1
    assert excursion["vibration_share"] >= 0.9


def test_feasible_and_infeasible_separate(figures) -> None:
    assert figures["auroc"] >= 0.95


def test_models_scored_at_their_pose_noise_keep_noisy_feasible_motion_feasible(trained) -> None:
    # Demonstrations arrive through a pose source with its own noise: sigma_f is calibrated
    # for a range of it, and the source's noise picks the level.
    models, test, _ = trained
    table = models.sigma_f_by_noise
    assert table["pose_noise"][0] == 0 and table["pose_noise"] == sorted(table["pose_noise"])
    np.testing.assert_allclose(models.sigma_f, table["sigma_f"][0])
    at_noise = models.at_pose_noise(JITTER)
    assert at_noise.pose_noise == JITTER and np.all(at_noise.sigma_f > models.sigma_f)
    # Feasible demonstrations as motion capture records them keep weight 1.
    demos = [p for name in FAMILIES[TASK] for p in family(TASK, name, 2, seed=100)]
    exact = np.concatenate([r.f_t for r in models.feasibility_many(demos)])
    calibrated = np.concatenate([r.f_t for r in at_noise.feasibility_many(demos)])
    assert np.mean(calibrated >= 0.7) >= 0.97
    assert np.median(calibrated) > np.median(exact)
    # Held-out robot motion with the same noise: its median stays where exact poses are.
    noisy = [at_noise.feasibility(p).f_t for p in noisy_poses([e.poses for e in test], JITTER)]
    assert np.median(np.concatenate(noisy)) >= 0.9
    # Between levels sigma_f is interpolated; past the last level the models refuse.
    between = models.at_pose_noise(2.5e-4).sigma_f
    assert np.all(between >= models.at_pose_noise(2e-4).sigma_f - 1e-12)
    assert np.all(between <= at_noise.sigma_f + 1e-12)
    with pytest.raises(ValueError, match="past the 2 mm"):
        models.at_pose_noise(0.01)
    with pytest.raises(ValueError, match="pose_noise"):
        models.at_pose_noise(-1e-4)


def test_models_calibrated_on_exact_poses_only_warn_when_asked_for_noise(trained) -> None:
    models, _, _ = trained
    old = DynamicsModels(**{**models.config, "sigma_f_by_noise": None})
    with pytest.warns(UserWarning, match="exact poses only"):
        np.testing.assert_array_equal(old.at_pose_noise(3e-4).sigma_f, models.sigma_f)


def test_paper_formula_misses_single_axis_violations(trained) -> None:
    models, test, calibration = trained
    paper = models.with_estimator("paper", paper_sigma_f(models, calibration))
    paper_figures = evaluate_feasibility(paper, test, seed=0)
    # Mean over six components: a pose far past the reach along one axis still looks fine.
    assert paper_figures["excursion_50mm"]["median_f"] > 0.7
    assert paper_figures["excursion_50mm"]["vibration_share"] < 0.1


def test_outputs_have_the_documented_shapes_and_ranges(trained) -> None:
    models, test, _ = trained
    poses = test[0].poses
    result = models.feasibility(poses)
    assert result.f_t.shape == (len(poses),) and result.f_td.shape == (len(poses), 6)
    assert result.actions.shape == (len(poses), 6)
    assert np.all((result.f_td >= 0) & (result.f_td <= 1)) and np.all(result.f_t <= 1)
    np.testing.assert_allclose(result.f_t, result.f_td.min(axis=1))


@pytest.mark.parametrize("length", [0, 1, 2, 3])
def test_short_sequences_are_defined(trained, length: int) -> None:
    models, test, _ = trained
    result = models.feasibility(test[0].poses[:length])
    assert result.f_t.shape == (length,)
    if length == 1:  # a single pose at rest is feasible
        assert result.f_t[0] > 0.9


def test_online_estimator_matches_offline(trained) -> None:
    models, test, _ = trained
    poses = overspeed_replay(test[0].poses, 0.5, models.dt)[:40]
    offline = models.feasibility(poses)
    online = OnlineFeasibility(models)
    steps = [online.update(p) for p in poses] + [online.finish()]
    assert steps[0] is None
    steps = steps[1:]
    assert [s.step for s in steps] == list(range(len(poses)))
    np.testing.assert_allclose([s.f_t for s in steps], offline.f_t, atol=1e-5)
    np.testing.assert_allclose([s.action for s in steps], offline.actions, atol=1e-4)
    pwm = np.array([s.pwm for s in steps])
    assert np.all((pwm == 0) | (pwm >= 0.7)) and pwm.max() > 0


def test_numpy_inference_equals_torch(trained) -> None:
    models, test, _ = trained
    poses = test[0].poses
    prev, cur, nxt = poses[:-2], poses[1:-1], poses[2:]
    small = np.vstack(
        [models.inverse(prev[i : i + 1], cur[i : i + 1], nxt[i : i + 1]) for i in range(50)]
    )
    big = models.inverse(prev, cur, nxt)[:50]
    np.testing.assert_allclose(small, big, atol=1e-4)
    actions = big
    small = np.vstack(
        [
            models.forward_delta(prev[i : i + 1], cur[i : i + 1], actions[i : i + 1])
            for i in range(50)
        ]
    )
    with torch.inference_mode():  # 50 transitions run in numpy: compare with torch itself
        step = torch.as_tensor(pose_difference(cur[:50], prev[:50]), dtype=torch.float32)
        out = models.fdm_normalized(
            torch.as_tensor(cur[:50], dtype=torch.float32),
            step,
            torch.as_tensor(actions, dtype=torch.float32),
        )
        torch_delta = (out * models.delta_std + models.delta_mean).double().numpy()
    np.testing.assert_allclose(small, torch_delta, atol=1e-6)


def test_save_and_load_round_trip(trained, tmp_path) -> None:
    models, test, _ = trained
    models.save_pretrained(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "README.md",
        "config.json",
        "model.safetensors",
    ]
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["task"] == TASK and config["fps"] == 20.0
    assert config["sigma_f"] == pytest.approx(models.sigma_f.tolist())
    loaded = DynamicsModels.from_pretrained(tmp_path)
    assert loaded.robot_limits == models.robot_limits and loaded.task == TASK
    np.testing.assert_array_equal(
        loaded.feasibility(test[0].poses).f_t, models.feasibility(test[0].poses).f_t
    )


def test_excursion_detour_goes_50mm_out_at_a_feasible_pace() -> None:
    low, high = PegInsertionEnv.workspace_low, PegInsertionEnv.workspace_high
    still = np.tile([0.0, 0.0, 0.1, 0.0, 0.0, 0.0], (40, 1))
    for seed in range(5):
        path = excursion_path(still, low, high, np.random.default_rng(seed), 0.05)
        outside = np.maximum(low - path[:, :3], path[:, :3] - high).max()
        assert outside == pytest.approx(0.05, abs=1e-9)
        speed = np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1) / 0.05
        assert speed.max() < RobotLimits().max_linear_speed


def test_nan_poses_name_the_frames(trained) -> None:
    models, test, _ = trained
    poses = test[0].poses[:10].copy()
    poses[3, 2] = np.nan
    poses[7, 4] = np.inf
    with pytest.raises(ValueError, match=r"\[3, 7\]"):
        models.feasibility(poses)
    with pytest.raises(ValueError, match="NaN or inf"):
        OnlineFeasibility(models).update(poses[3])


@pytest.mark.parametrize("sigma", [0.0, -1.0, [0.01] * 5 + [0.0], np.nan])
def test_bad_sigma_f_is_named(sigma) -> None:
    with pytest.raises(ValueError, match="sigma_f"):
        DynamicsModels(TASK, sigma_f=sigma)


def test_models_refuse_another_task_fps_or_robot(trained) -> None:
    models, _, _ = trained
    models.check_compatible(TASK, 20, RobotLimits())
    with pytest.raises(ValueError, match="task"):
        models.check_compatible("fabco/CircleTracing-v0", 20)
    with pytest.raises(ValueError, match="fps"):
        models.check_compatible(TASK, 30)
    with pytest.raises(ValueError, match="robot limits"):
        models.check_compatible(TASK, 20, RobotLimits(max_linear_speed=0.5))


def test_bad_constructor_arguments() -> None:
    with pytest.raises(ValueError, match="unknown task"):
        DynamicsModels("fabco/Nope-v0")
    with pytest.raises(ValueError, match="estimator"):
        DynamicsModels(TASK, estimator="magic")
    with pytest.raises(ValueError, match="tau"):
        OnlineFeasibility(DynamicsModels(TASK), tau=1.5)


def test_same_seed_same_models() -> None:
    episodes = list(robot_data_episodes(TASK, 4, seed=3))
    a = train_dynamics(episodes, TASK, epochs=2, seed=5, progress=False).models
    b = train_dynamics(episodes, TASK, epochs=2, seed=5, progress=False).models
    for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert torch.equal(x, y), name
    assert np.array_equal(a.sigma_f, b.sigma_f)
