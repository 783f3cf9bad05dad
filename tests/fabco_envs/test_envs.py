"""The two task envs as Gymnasium users see them: registration, API checks, determinism."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fabco_envs

ENV_IDS = fabco_envs.ENV_IDS
NORMALISE_ADVICE = "we recommend using a symmetric and normalized space"


def _check_env_strict(env: gym.Env) -> None:
    """check_env with every warning an error, except the advice to normalise Box actions."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)  # rendering: tested below
    others = [w for w in caught if NORMALISE_ADVICE not in str(w.message)]
    assert not others, [str(w.message) for w in others]


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("mode", ["robot", "demonstration"])
def test_check_env_passes(env_id: str, mode: str) -> None:
    env = gym.make(env_id, mode=mode, render_mode="rgb_array").unwrapped
    _check_env_strict(env)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes_with_images(env_id: str) -> None:
    env = gym.make(env_id, obs_type="pixels_agent_pos", width=64, height=48).unwrapped
    _check_env_strict(env)
    obs, _ = env.reset(seed=0)
    assert obs["pixels"]["front"].shape == (48, 64, 3)
    assert obs["pixels"]["front"].std() > 0  # a real picture, not a blank buffer
    env.close()


def test_make_with_module_prefix_registers_on_demand() -> None:
    env = gym.make("fabco_envs:fabco/PegInsertion-v0")
    assert env.spec.max_episode_steps == 300
    assert gym.spec("fabco/CircleTracing-v0").max_episode_steps == 600
    assert env.metadata["render_fps"] == 20
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_are_float32_and_bounded(env_id: str) -> None:
    env = gym.make(env_id)
    for space in (env.observation_space, env.action_space):
        assert space.dtype == np.float32
        assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    limits = fabco_envs.RobotLimits()
    assert np.all(env.action_space.high[:3] > limits.max_linear_speed)
    assert np.all(env.action_space.high[3:] > limits.max_angular_speed)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_actions_bitwise_identical(env_id: str) -> None:
    actions = np.random.default_rng(3).uniform(-0.3, 0.3, (200, 6)).astype(np.float32)

    def rollout() -> np.ndarray:
        env = gym.make(env_id, max_episode_steps=1000)
        obs, _ = env.reset(seed=7)
        observations = [obs]
        for action in actions:
            obs, _, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            if terminated or truncated:
                obs, _ = env.reset(seed=7)
        return np.array(observations)

    first, second = rollout(), rollout()
    assert first.tobytes() == second.tobytes()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_round_trip_continues_identically(env_id: str) -> None:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.05, 0.02, 0.1, 0.0, 0.0, 0.2], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    action = np.array([-0.1, 0.05, 0.05, 0.1, 0.0, 0.0], np.float32)
    for _ in range(5):
        a, b = env.step(action), clone.step(action)
        assert np.array_equal(a[0], b[0]) and a[1:4] == b[1:4]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_renders_headless(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()


def test_human_render_without_display_says_to_use_egl(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="MUJOCO_GL=egl"):
        gym.make("fabco/PegInsertion-v0", render_mode="human")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_info_holds_the_documented_flags(env_id: str) -> None:
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    task_flag = "obstacle_contact" if "Peg" in env_id else "laps"
    for key in ("is_success", "workspace_violation", task_flag):
        assert key in info
    _, reward, _, _, info = env.step(np.zeros(6, np.float32))
    assert reward == 0.0 and info["is_success"] is False


def test_environment_state_observation_holds_the_target() -> None:
    env = gym.make("fabco/PegInsertion-v0", obs_type="environment_state_agent_pos")
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["environment_state"], [-0.15, 0.0, 0.06], atol=1e-6)
    assert obs["agent_pos"].shape == (6,)
