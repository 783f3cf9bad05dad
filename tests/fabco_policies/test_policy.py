"""Chunking policy, its training set, trainer, Hub round trip and run-time ensembling."""

from __future__ import annotations

import json
from unittest.mock import ANY

import numpy as np
import pytest
import torch

from fabco_feasibility.robot_prior import lag_lead
from fabco_policies.policy import ChunkingPolicy, history_features, window_features
from fabco_policies.training import make_chunks, plot_loss_curve, train_policy

torch.set_num_threads(1)

SMALL = {
    "hidden": 32,
    "batch_size": 64,
    "progress": False,
    "history": 0,
    "label_lead": 0.0,
    "labels": "idm",  # the trainer's mechanics on the episodes' own actions
}
"""Small, pose-only policies (the direction of travel has its own tests below) trained on
the synthetic actions as they are (the label lead has its own test)."""


def _linear_episodes(n: int = 4, T: int = 40, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """Trajectories s_{t+1} = s_t + dt·a_t, a_t = A s_t: every chunk step is linear in s_t."""
    rng = np.random.default_rng(seed)
    B = 0.5 * np.random.default_rng(123).normal(size=(6, 6))
    A = B - B.T - 0.5 * np.eye(6)  # rotation plus decay: stays bounded
    episodes = []
    for _ in range(n):
        states = np.empty((T, 6))
        states[0] = rng.uniform(-1.0, 1.0, size=6)
        for t in range(T - 1):
            states[t + 1] = states[t] + 0.05 * (A @ states[t])
        episodes.append({"states": states, "actions": states @ A.T, "weights": np.ones(T)})
    return episodes


def _state_dicts_equal(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[key], sb[key]) for key in sa)


def test_make_chunks_masks_past_episode_end() -> None:
    states = np.arange(6, dtype=float).reshape(3, 2)
    actions = np.array([[1.0], [2.0], [3.0]])
    weights = np.array([1.0, 0.5, 1.0])
    inputs, targets, mask = make_chunks(states, actions, weights, k=4)
    np.testing.assert_array_equal(inputs, states)
    np.testing.assert_array_equal(targets[..., 0], [[1, 2, 3, 0], [2, 3, 0, 0], [3, 0, 0, 0]])
    # mask[t, i] = w_{t+i}: the weights multiply the mask; past the end it is 0.
    np.testing.assert_array_equal(mask, [[1, 0.5, 1, 0], [0.5, 1, 0, 0], [1, 0, 0, 0]])
    assert targets.shape == (3, 4, 1) and mask.shape == (3, 4)


def test_make_chunks_rejects_bad_input() -> None:
    s, a = np.zeros((5, 6)), np.zeros((5, 6))
    with pytest.raises(ValueError, match="length mismatch"):
        make_chunks(s, a, np.ones(4), k=8)
    with pytest.raises(ValueError, match=">= 0"):
        make_chunks(s, a, -np.ones(5), k=8)
    with pytest.raises(ValueError, match="k must be"):
        make_chunks(s, a, np.ones(5), k=0)


def test_all_zero_weights_raise_before_training() -> None:
    episodes = _linear_episodes(n=2, T=10)
    for ep in episodes:
        ep["weights"] = np.zeros(10)
    with pytest.raises(ValueError, match="no feasible steps to learn from"):
        train_policy(episodes, epochs=1, **SMALL)


def test_fpl_false_ignores_weights() -> None:
    episodes = _linear_episodes(n=2, T=20)
    zero = [dict(ep, weights=np.zeros(20)) for ep in episodes]
    random = [dict(ep, weights=np.random.default_rng(1).random(20)) for ep in episodes]
    unweighted = [{"states": ep["states"], "actions": ep["actions"]} for ep in episodes]
    runs = [train_policy(eps, fpl=False, epochs=3, **SMALL) for eps in (zero, random, unweighted)]
    assert _state_dicts_equal(runs[0][0], runs[1][0])
    assert _state_dicts_equal(runs[0][0], runs[2][0])
    with_fpl, _ = train_policy(random, fpl=True, epochs=3, **SMALL)
    assert not _state_dicts_equal(with_fpl, runs[1][0])


def test_fpl_ignores_zero_weight_episode() -> None:
    good = _linear_episodes(n=3, T=40)
    # The same states with made-up actions, rejected by their zero weights.
    bad = [
        {"states": ep["states"], "actions": np.full((40, 6), 5.0), "weights": np.zeros(40)}
        for ep in good
    ]
    policy, history = train_policy(good + bad, epochs=60, lr=3e-3, **SMALL)
    assert history["n_weighted_steps"] == 120
    actions = np.concatenate([ep["actions"] for ep in good])
    # Normalisation statistics come from the weighted steps only.
    np.testing.assert_allclose(policy.action_mean.numpy(), actions.mean(axis=0), atol=1e-5)
    states = np.concatenate([ep["states"] for ep in good])
    err = np.abs(policy.predict_chunk(states)[:, 0] - actions).mean()
    assert err < 0.1 * np.abs(5.0 - actions).mean()


def test_tiny_policy_learns_linear_mapping() -> None:
    episodes = _linear_episodes(n=4, T=50)
    policy, history = train_policy(episodes, k=4, epochs=80, lr=3e-3, **SMALL)
    assert len(history["loss"]) == 80
    assert history["loss"][-1] < 0.1 * history["loss"][0]
    ep = episodes[0]
    chunk = policy.predict_chunk(ep["states"])  # (T, k, A)
    assert chunk.shape == (50, 4, 6)
    scale = np.abs(ep["actions"]).mean()
    assert np.abs(chunk[:, 0] - ep["actions"]).mean() < 0.1 * scale
    assert np.abs(chunk[:-1, 1] - ep["actions"][1:]).mean() < 0.1 * scale


def test_same_seed_same_parameters_and_global_rng_untouched() -> None:
    episodes = _linear_episodes(n=2, T=20)
    rng_state = torch.get_rng_state()
    a, _ = train_policy(episodes, epochs=3, seed=7, **SMALL)
    assert torch.equal(torch.get_rng_state(), rng_state)
    b, _ = train_policy(episodes, epochs=3, seed=7, **SMALL)
    c, _ = train_policy(episodes, epochs=3, seed=8, **SMALL)
    assert _state_dicts_equal(a, b)
    assert not _state_dicts_equal(a, c)


def test_save_load_round_trip(tmp_path) -> None:
    limits = {"max_linear_speed": 0.25, "max_angular_speed": 1.0, "reach_margin": 0.02}
    policy, _ = train_policy(
        _linear_episodes(n=2, T=20),
        epochs=2,
        task="fabco/PegInsertion-v0",
        fps=20.0,
        robot_limits=limits,
        **SMALL,
    )
    policy.save_pretrained(tmp_path)
    files = {p.name for p in tmp_path.iterdir()}
    assert {"model.safetensors", "config.json"} <= files
    assert not any(name.endswith((".bin", ".pt", ".pth", ".pkl", ".pickle")) for name in files)
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved == {**policy.config, "fabco_class": "ChunkingPolicy", "fabco_sha256": ANY}
    assert set(saved["fabco_sha256"]) == {"model.safetensors"}

    loaded = ChunkingPolicy.from_pretrained(tmp_path)
    assert loaded.config == policy.config
    assert loaded.config["robot_limits"] == limits and loaded.k == 8 and loaded.hidden == 32
    assert _state_dicts_equal(loaded, policy)  # weights and normalisation buffers
    states = np.random.default_rng(0).normal(size=(10, 6))
    np.testing.assert_array_equal(loaded.predict_chunk(states), policy.predict_chunk(states))
    for s in states:
        np.testing.assert_array_equal(loaded.select_action(s), policy.select_action(s))


def test_robot_limits_must_be_json() -> None:
    with pytest.raises(TypeError, match="JSON"):
        ChunkingPolicy(robot_limits={"speed": np.float32(0.25)})


def test_select_action_of_constant_chunk_is_that_constant() -> None:
    policy = ChunkingPolicy(hidden=16).eval()
    last = policy.net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
    const = np.array([0.1, -0.2, 0.05, 0.0, 0.3, -1.0])
    policy.set_normalization(np.zeros(6), np.ones(6), const, np.full(6, 2.0))
    policy.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        np.testing.assert_allclose(policy.select_action(rng.normal(size=6)), const, atol=1e-6)


def test_reset_clears_the_ensembler() -> None:
    torch.manual_seed(0)
    policy = ChunkingPolicy(hidden=16).eval()
    states = np.random.default_rng(0).normal(size=(5, 6))
    first = policy.select_action(states[0])
    # Right after a reset only the newest prediction covers the step: its first element.
    np.testing.assert_allclose(first, policy.predict_chunk(states[0])[0], rtol=1e-5, atol=1e-6)
    for s in states[1:]:
        policy.select_action(s)
    assert not np.allclose(policy.select_action(states[0]), first)
    policy.reset()
    np.testing.assert_allclose(policy.select_action(states[0]), first, rtol=1e-6, atol=1e-7)


def test_select_action_rejects_wrong_shape() -> None:
    with pytest.raises(ValueError, match="shape"):
        ChunkingPolicy(hidden=8).select_action(np.zeros(5))


def test_plot_loss_curve(tmp_path) -> None:
    path = plot_loss_curve({"loss": [1.0, 0.5, 0.2]}, tmp_path / "plots" / "loss.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _ring(direction: float, laps: float = 1.5, T: int = 120) -> np.ndarray:
    """Poses (T, 6) tracing a 50 mm circle from angle 0 in ``direction`` (+1: counter-
    clockwise) at constant speed, the twist as the action."""
    angle = direction * np.linspace(0.0, 2 * np.pi * laps, T)
    poses = np.zeros((T, 6))
    poses[:, 0], poses[:, 1] = 0.05 * np.cos(angle), 0.05 * np.sin(angle)
    return poses


def test_direction_of_travel_features() -> None:
    poses = _ring(1.0)
    features = history_features(poses, 3, fps=20.0)
    assert features.shape == (len(poses), 9)
    np.testing.assert_allclose(features[:, :6], poses, atol=1e-7)
    # Before the first pose the robot is at rest there: no direction at the first step.
    np.testing.assert_allclose(features[0, 6:], 0.0, atol=1e-7)
    # Moving (here about 0.17 m/s, well above DIRECTION_SPEED) the direction is a unit vector
    # along the motion of the last 3 steps.
    d = poses[10, :3] - poses[7, :3]
    np.testing.assert_allclose(features[10, 6:], d / np.linalg.norm(d), rtol=1e-5)
    # Slow motion shrinks it towards 0 instead of amplifying noise.
    still = np.zeros((5, 6))
    still[:, 0] = np.arange(5) * 1e-5
    assert np.linalg.norm(history_features(still, 3, 20.0)[-1, 6:]) < 0.05
    assert history_features(poses, 0, 20.0).shape == (len(poses), 6)
    np.testing.assert_array_equal(window_features(poses[7:11], 20.0), features[10])


def test_select_action_sees_the_same_direction_as_training() -> None:
    torch.manual_seed(0)
    policy = ChunkingPolicy(hidden=16, history=3).eval()
    poses = _ring(-1.0, T=30)
    features = torch.from_numpy(history_features(poses, 3, 20.0))
    with torch.no_grad():
        first_steps = policy(policy.normalize_features(features))[:, 0]
    first_steps = first_steps * policy.action_std + policy.action_mean
    policy.reset()
    # k = 8 predictions are ensembled, so compare the very first step, then the chunk API.
    np.testing.assert_allclose(policy.select_action(poses[0]), first_steps[0], atol=1e-6)
    chunk = policy.predict_chunk(poses[12], past=poses[9:12])
    np.testing.assert_allclose(chunk[0], first_steps[12].numpy(), atol=1e-6)
    np.testing.assert_allclose(
        policy.predict_chunk(poses[:1])[0, 0], first_steps[0].numpy(), atol=1e-6
    )
    with pytest.raises(ValueError, match="past must have shape"):
        policy.predict_chunk(poses[12], past=poses[10:12])
    with pytest.raises(ValueError, match="6-D pose"):
        ChunkingPolicy(state_dim=4, history=3)
    with pytest.raises(ValueError, match="history"):
        ChunkingPolicy(history=-1)
    with pytest.raises(ValueError, match="direction_noise"):
        train_policy([{"states": poses, "actions": poses}], direction_noise=-1.0, **SMALL)


def test_the_trainer_leads_the_labels_by_the_robots_lag_when_asked() -> None:
    episodes = _linear_episodes(n=2, T=20)
    policy, _ = train_policy(episodes, epochs=1, **{**SMALL, "label_lead": None})
    led = np.concatenate([lag_lead(ep["actions"], 0.05, 0.06) for ep in episodes])
    np.testing.assert_allclose(policy.action_mean.numpy(), led.mean(axis=0), rtol=1e-4, atol=1e-5)
    plain, _ = train_policy(episodes, epochs=1, **SMALL)
    raw = np.concatenate([ep["actions"] for ep in episodes])
    np.testing.assert_allclose(plain.action_mean.numpy(), raw.mean(axis=0), rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="label_lead"):
        train_policy(episodes, epochs=1, **{**SMALL, "label_lead": -0.1})


def test_the_direction_of_travel_tells_opposite_demonstrations_apart() -> None:
    """Two demonstrations pass the same poses in opposite directions: the pose alone gives
    two opposite actions at each pose (the policy blends them), the direction of travel
    tells them apart."""
    dt = 0.05
    episodes = []
    for direction in (1.0, -1.0):
        poses = _ring(direction)
        twist = np.zeros_like(poses)
        twist[:-1] = np.diff(poses, axis=0) / dt
        twist[-1] = twist[-2]
        episodes.append({"states": poses, "actions": twist, "weights": np.ones(len(poses))})
    train = {**SMALL, "epochs": 150, "lr": 3e-3, "corrective_noise": None}
    with_history, _ = train_policy(episodes, **{**train, "history": 3})
    pose_only, _ = train_policy(episodes, **train)
    speed = np.linalg.norm(episodes[0]["actions"][5, :2])
    for ep in episodes:
        t = 30  # mid-lap: the pose alone is ambiguous here
        truth = ep["actions"][t, :2]
        cont = with_history.predict_chunk(ep["states"][t], past=ep["states"][t - 3 : t])[0, :2]
        assert np.linalg.norm(cont - truth) < 0.25 * speed, (cont, truth)
        blend = pose_only.predict_chunk(ep["states"][t])[0, :2]
        assert np.linalg.norm(blend - truth) > 0.5 * speed, (blend, truth)


def test_a_policy_with_a_direction_round_trips(tmp_path) -> None:
    episodes = [{"states": _ring(1.0), "actions": np.zeros((120, 6)), "weights": np.ones(120)}]
    policy, _ = train_policy(episodes, epochs=1, **{**SMALL, "history": 3})
    assert policy.history == 3
    policy.save_pretrained(tmp_path)
    loaded = ChunkingPolicy.from_pretrained(tmp_path)
    assert loaded.config == policy.config and _state_dicts_equal(loaded, policy)
    for pose in _ring(1.0, T=12):
        np.testing.assert_array_equal(loaded.select_action(pose), policy.select_action(pose))
