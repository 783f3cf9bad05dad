"""Bad input gets a clear error and leaves the env as it was."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import fabco_envs
from fabco_envs import PegInsertionEnv, RobotLimits


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_entry_and_changes_nothing(bad: float) -> None:
    env = gym.make("fabco/PegInsertion-v0").unwrapped
    env.reset(seed=0)
    env.step(np.array([0.1, 0, 0.1, 0, 0, 0], np.float32))
    before_qpos, before_qvel, before_time = (
        env.data.qpos.copy(),
        env.data.qvel.copy(),
        env.data.time,
    )
    action = np.array([0.1, 0, 0.1, 0, bad, 0], np.float32)
    with pytest.raises(ValueError, match="wy="):
        env.step(action)
    assert np.array_equal(env.data.qpos, before_qpos) and np.array_equal(env.data.qvel, before_qvel)
    assert env.data.time == before_time


@pytest.mark.parametrize("shape", [(5,), (6, 1), (7,), ()])
def test_wrong_action_shape(shape: tuple[int, ...]) -> None:
    env = gym.make("fabco/CircleTracing-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        env.step(np.zeros(shape, np.float32))


def test_out_of_bound_finite_action_is_clipped() -> None:
    huge, bounded = (gym.make("fabco/PegInsertion-v0", max_episode_steps=50) for _ in range(2))
    for env in (huge, bounded):
        env.reset(seed=0, options={"initial_pose": [0.0, 0.0, 0.2, 0, 0, 0]})
    high = bounded.action_space.high
    for _ in range(5):
        a, b = huge.step(high * 1000), bounded.step(high)
    assert np.array_equal(a[0], b[0])


def test_unknown_reset_option_is_named() -> None:
    env = gym.make("fabco/PegInsertion-v0")
    with pytest.raises(ValueError, match="start_pose"):
        env.reset(options={"start_pose": [0, 0, 0, 0, 0, 0]})


def test_initial_pose_outside_reach_says_which_axis() -> None:
    env = gym.make("fabco/CircleTracing-v0")
    with pytest.raises(ValueError, match=r"y=0\.300"):
        env.reset(options={"initial_pose": [0.0, 0.3, 0.1, 0, 0, 0]})
    with pytest.raises(ValueError, match="6 finite numbers"):
        env.reset(options={"initial_pose": [0.0, np.nan, 0.1, 0, 0, 0]})


def test_step_before_reset_is_the_gymnasium_error() -> None:
    with pytest.raises(ResetNeeded):
        gym.make("fabco/PegInsertion-v0").step(np.zeros(6, np.float32))
    with pytest.raises(ResetNeeded):
        PegInsertionEnv().step(np.zeros(6, np.float32))


def test_demonstration_pose_far_outside_is_refused() -> None:
    env = gym.make("fabco/PegInsertion-v0", mode="demonstration")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="z=2.000"):
        env.step(np.array([0.0, 0.0, 2.0, 0, 0, 0]))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"obs_type": "rgb"}, "obs_type"),
        ({"mode": "teleop"}, "mode"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode='ansi'.*:UserWarning")
def test_bad_constructor_arguments(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        gym.make("fabco/PegInsertion-v0", **kwargs)


@pytest.mark.parametrize(
    ("field", "value"),
    [("max_linear_speed", 0.0), ("lag", -1.0), ("max_angular_accel", np.nan)],
)
def test_bad_robot_limits_are_named(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        RobotLimits(**{field: value})


def test_robot_limits_round_trip_through_a_dict() -> None:
    limits = RobotLimits(max_linear_speed=0.3, reachable_box=((-1, -1, 0), (1, 1, 1)))
    assert RobotLimits.from_dict(limits.to_dict()) == limits
    assert fabco_envs.RobotLimits().to_dict()["max_linear_speed"] == 0.25


@pytest.mark.parametrize("bad", [np.nan, np.inf, -0.001, "0.002", None])
def test_reset_noise_scale_must_be_a_finite_number(bad: object) -> None:
    with pytest.raises(ValueError, match="reset_noise_scale must be a finite number"):
        gym.make("fabco/PegInsertion-v0", reset_noise_scale=bad)


def test_reset_noise_scale_larger_than_the_reach_box_allows_is_refused() -> None:
    with pytest.raises(ValueError, match=r"reset_noise_scale=10 .*reachable box along z"):
        gym.make("fabco/CircleTracing-v0", reset_noise_scale=10)
    gym.make("fabco/CircleTracing-v0", reset_noise_scale=0.02).reset(seed=0)


@pytest.mark.parametrize("size", [{"width": 0}, {"height": -5}, {"width": 32.5}, {"width": True}])
def test_image_size_must_be_positive_pixels(size: dict) -> None:
    name = next(iter(size))
    with pytest.raises(ValueError, match=f"{name} must be a positive number of pixels"):
        gym.make("fabco/PegInsertion-v0", obs_type="pixels_agent_pos", **size)


@pytest.mark.parametrize("env_id", [fabco_envs.PEG_INSERTION_ID, fabco_envs.CIRCLE_TRACING_ARM_ID])
@pytest.mark.parametrize("kwargs", [{"render_mode": "rgb_array"}, {"obs_type": "pixels_agent_pos"}])
def test_an_image_larger_than_the_framebuffer_is_refused_at_construction(
    env_id: str, kwargs: dict
) -> None:
    with pytest.raises(ValueError, match=r"width=100000, height=240: .*offscreen framebuffer"):
        gym.make(env_id, width=100000, **kwargs)
    env = gym.make(env_id, width=64, height=48, render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (48, 64, 3)
    env.close()


def test_robot_limits_of_the_wrong_type_get_a_clear_error() -> None:
    with pytest.raises(ValueError, match="max_linear_speed must be a positive number, got 'fast'"):
        RobotLimits("fast")
    with pytest.raises(TypeError, match="robot_limits must be a RobotLimits.*got str"):
        gym.make("fabco/PegInsertion-v0", robot_limits="fast")
    with pytest.raises(ValueError, match=r"unknown RobotLimits field\(s\) \['speed'\]"):
        gym.make("fabco/PegInsertion-v0", robot_limits={"speed": 0.1})
    with pytest.raises(ValueError, match="reachable_box must be"):
        RobotLimits(reachable_box="big")
    env = gym.make("fabco/PegInsertion-v0", robot_limits={"max_linear_speed": 0.1}).unwrapped
    assert env.robot_limits == RobotLimits(max_linear_speed=0.1)


@pytest.mark.parametrize("mode", ["robot", "demonstration"])
def test_complex_action_is_refused(mode: str) -> None:
    env = gym.make("fabco/PegInsertion-v0", mode=mode).unwrapped
    obs, _ = env.reset(seed=0)
    action = (obs if mode == "demonstration" else np.zeros(6)).astype(complex)
    action[0] += 0.01j
    with pytest.raises(ValueError, match="must be real numbers"):
        env.step(action)


@pytest.mark.parametrize("options", ["notadict", [("initial_pose", [0] * 6)], 3])
def test_reset_options_must_be_a_dict(options: object) -> None:
    env = gym.make("fabco/PegInsertion-v0")
    with pytest.raises(TypeError, match="options must be a dict"):
        env.reset(options=options)
