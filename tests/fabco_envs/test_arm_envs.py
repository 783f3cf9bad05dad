"""The v1 envs: the v0 tasks with a Franka Panda behind a Cartesian velocity interface.

What a user relies on: the Gymnasium contract (check_env, determinism, pickling), the
Cartesian rate limits as on v0, an arm that stops at its joint limits, survives a
singularity, aborts with a named fault when asked to, does not push through the table, the
wall or the vials, renders headless, and still solves the tasks with the scripted references.
Everything is measured from observations at the control rate, as a user would.
"""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.spatial.transform import Rotation

import fabco_envs
from fabco_envs import ArmLimits, RobotLimits, TrackingPolicy
from fabco_envs.circle_tracing import feasible_reference as circle_reference
from fabco_envs.peg_insertion import feasible_reference as peg_reference

ARM_IDS = fabco_envs.ARM_ENV_IDS
PEG, CIRCLE = fabco_envs.PEG_INSERTION_ARM_ID, fabco_envs.CIRCLE_TRACING_ARM_ID
DT = 0.05
NORMALISE_ADVICE = "we recommend using a symmetric and normalized space"


def _make(env_id: str, **kwargs) -> gym.Env:
    return gym.make(env_id, max_episode_steps=10_000, **kwargs).unwrapped


def _rollout(env, actions, initial_pose=None) -> tuple[np.ndarray, list[dict]]:
    """Poses (T + 1, 6) and infos, stepping on past termination (the arm keeps obeying)."""
    options = None if initial_pose is None else {"initial_pose": initial_pose}
    obs, info = env.reset(seed=0, options=options)
    poses, infos = [obs], [info]
    for action in actions:
        obs, _, _, _, info = env.step(np.asarray(action, np.float32))
        poses.append(obs)
        infos.append(info)
    return np.array(poses, dtype=float), infos


# ---------------------------------------------------------------- Gymnasium contract
@pytest.mark.parametrize("env_id", ARM_IDS)
@pytest.mark.parametrize("mode", ["robot", "demonstration"])
def test_check_env_passes_strictly(env_id: str, mode: str) -> None:
    env = gym.make(env_id, mode=mode).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    others = [w for w in caught if NORMALISE_ADVICE not in str(w.message)]
    assert not others, [str(w.message) for w in others]
    env.close()


@pytest.mark.parametrize("env_id", ARM_IDS)
def test_same_seed_same_actions_bitwise_identical(env_id: str) -> None:
    actions = np.random.default_rng(3).uniform(-0.3, 0.3, (80, 6)).astype(np.float32)

    def rollout() -> np.ndarray:
        env = gym.make(env_id, max_episode_steps=1000)
        obs, _ = env.reset(seed=7)
        observations = [obs]
        for action in actions:
            obs, _, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            if terminated or truncated:
                obs, _ = env.reset(seed=7)
        env.close()
        return np.array(observations)

    assert rollout().tobytes() == rollout().tobytes()


@pytest.mark.parametrize("env_id", ARM_IDS)
def test_pickle_round_trip_continues_identically(env_id: str) -> None:
    env = _make(env_id)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.05, 0.02, 0.1, 0.0, 0.0, 0.2], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    action = np.array([-0.1, 0.05, 0.05, 0.1, 0.0, 0.0], np.float32)
    for _ in range(5):
        a, b = env.step(action), clone.step(action)
        assert np.array_equal(a[0], b[0]) and a[1:4] == b[1:4]


@pytest.mark.parametrize("env_id", ARM_IDS)
def test_v1_keeps_the_v0_spaces_and_info_and_adds_the_arm_diagnostics(env_id: str) -> None:
    arm, floating = gym.make(env_id), gym.make(env_id.replace("Arm-v0", "-v0"))
    assert arm.observation_space == floating.observation_space
    assert arm.action_space == floating.action_space
    assert arm.spec.max_episode_steps == floating.spec.max_episode_steps
    _, info = arm.reset(seed=0)
    _, v0_info = floating.reset(seed=0)
    assert set(v0_info) <= set(info)
    assert info["robot_fault"] == ""
    assert 0.0 < info["joint_limit_margin"] < np.pi
    assert info["joint_nearest_limit"].startswith("joint")
    assert info["jacobian_min_singular_value"] > 0.05


def test_start_pose_reads_zero_angles_with_the_peg_down() -> None:
    env = _make(PEG, reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    assert np.allclose(obs, env.initial_pose, atol=1e-4)
    # The peg points down: the tip is below the hand.
    tip = env.data.site_xpos[env.model.site("panda/tool").id]
    hand = env.data.xpos[env.model.body("panda/panda0_link7").id]
    assert hand[2] - tip[2] > 0.3


def test_joint_limits_are_read_from_the_model() -> None:
    env = _make(CIRCLE)
    franka_joint4 = env.joint_range[3]
    assert franka_joint4[0] == pytest.approx(-3.0718) and franka_joint4[1] < 0
    narrower = tuple((lo / 2, hi / 2) for lo, hi in env.joint_range)
    custom = _make(CIRCLE, arm_limits=ArmLimits(joint_range=narrower))
    assert np.allclose(custom.joint_range, np.array(narrower))


# ---------------------------------------------------------------- Cartesian rate limits
def test_linear_speed_saturates_within_five_percent() -> None:
    limits = RobotLimits()
    env = _make(CIRCLE)
    poses, _ = _rollout(env, np.tile([1.0, 0, 0, 0, 0, 0], (14, 1)), [-0.11, 0, 0.1, 0, 0, 0])
    speed = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / DT
    assert speed.max() <= 1.05 * limits.max_linear_speed
    assert speed[8:].min() >= 0.95 * limits.max_linear_speed


def test_angular_speed_saturates_within_five_percent() -> None:
    limits = RobotLimits()
    env = _make(CIRCLE)
    poses, _ = _rollout(env, np.tile([0, 0, 0, 0, 0, 4.0], (14, 1)), [0, 0, 0.1, 0, 0, -0.6])
    yaw_rate = np.abs(np.diff(np.unwrap(poses[:, 5]))) / DT
    assert yaw_rate.max() <= 1.05 * limits.max_angular_speed
    assert yaw_rate[8:].min() >= 0.95 * limits.max_angular_speed


def test_acceleration_stays_within_five_percent() -> None:
    limits = RobotLimits()
    env = _make(CIRCLE)
    command = [0.25, 0, 0, 0, 0, 0]
    actions = np.vstack([np.tile(command, (12, 1)), -np.tile(command, (12, 1))])
    poses, _ = _rollout(env, actions, [-0.1, 0, 0.1, 0, 0, 0])
    velocity = np.diff(poses[:, 0]) / DT
    acceleration = np.abs(np.diff(velocity)) / DT
    assert acceleration.max() <= 1.05 * limits.max_linear_accel
    assert velocity[8] >= 0.2  # it does accelerate at the limit


# ---------------------------------------------------------------- joint space
def test_a_joint_driven_to_its_limit_stops_there() -> None:
    # Spinning the tool about its vertical axis winds joint 7 to its end.
    env = _make(CIRCLE)
    _, infos = _rollout(env, np.tile([0, 0, 0, 0, 0, 1.0], (140, 1)), [0, 0, 0.1, 0, 0, 0])
    margins = np.array([info["joint_limit_margin"] for info in infos])
    assert margins.min() >= -1e-3  # never past a limit
    assert margins[-1] < 0.1  # it got there (the IK slows the approach within a few degrees)
    q = env.joint_positions
    assert np.all(q >= env.joint_range[:, 0] - 1e-3) and np.all(q <= env.joint_range[:, 1] + 1e-3)
    # The command is scaled down along its direction: the tool stops turning and does not
    # wander off sideways.
    yaw = env.pose[5]
    env.step(np.array([0, 0, 0, 0, 0, 1.0], np.float32))
    assert abs(env.pose[5] - yaw) < 0.005
    assert np.linalg.norm(env.pose[:3] - [0, 0, 0.1]) < 0.01


def test_a_motion_through_a_singularity_stays_finite_and_within_limits() -> None:
    # Straight away from the base at full speed: the arm stretches out to its reach, where
    # the Jacobian loses rank, and keeps being pushed there.
    env = _make(CIRCLE)
    poses, infos = _rollout(env, np.tile([0, -1.0, 0.3, 0, 0, 0], (120, 1)), [0, 0, 0.1, 0, 0, 0])
    assert np.all(np.isfinite(poses))
    sigma = np.array([info["jacobian_min_singular_value"] for info in infos])
    assert sigma.min() < 0.5 * sigma[0]  # it did get close to the singularity
    speed = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / DT
    assert speed.max() <= 1.05 * RobotLimits().max_linear_speed
    assert np.all(np.abs(env.joint_velocities) <= 1.05 * np.array(ArmLimits().max_joint_velocity))
    assert np.all(np.isfinite(env.data.qacc))


def _largest_joint_acceleration(env, actions, initial_pose) -> float:
    """Largest |delta qdot| / (amax dt) over the steps of a rollout, the joint velocities
    measured from the joint positions at the control rate (after the first step)."""
    env.reset(seed=0, options={"initial_pose": initial_pose})
    q = [env.joint_positions]
    for action in actions:
        env.step(np.asarray(action, np.float32))
        q.append(env.joint_positions)
    velocity = np.diff(np.array(q), axis=0) / DT
    limit = np.array(ArmLimits().max_joint_acceleration)
    return float((np.abs(np.diff(velocity, axis=0)) / DT / limit).max())


def test_joints_never_accelerate_past_their_limits_near_a_singularity() -> None:
    # Towards the stretched-out arm at full speed, the joints would change speed at three
    # times Franka's limits for the same tool motion; the controller holds them to it.
    actions, start = np.tile([0, -1.0, 0.3, 0, 0, 0], (120, 1)), [0, 0, 0.1, 0, 0, 0]
    assert _largest_joint_acceleration(_make(CIRCLE), actions, start) <= 1.02
    unlimited = ArmLimits(max_joint_acceleration=(1e4,) * 7)
    assert _largest_joint_acceleration(_make(CIRCLE, arm_limits=unlimited), actions, start) > 2


def test_reach_is_not_a_box_the_tool_stops_at_the_arm_reach() -> None:
    env = _make(CIRCLE)
    poses, _ = _rollout(env, np.tile([0, -1.0, 0.3, 0, 0, 0], (120, 1)), [0, 0, 0.1, 0, 0, 0])
    base = np.array(env.arm_base_pos)
    distance = np.linalg.norm(poses[:, :2] - base[:2], axis=1)
    # It has all but stopped (it creeps along the singular boundary at ~1 cm/s), short of
    # Franka's reach (0.855 m) plus the 0.35 m tool.
    creep = np.linalg.norm(np.diff(poses[-10:, :3], axis=0), axis=1).mean() / DT
    assert creep < 0.1 * RobotLimits().max_linear_speed
    assert distance.max() < 1.2


# ---------------------------------------------------------------- abort mode
ABORT = ArmLimits(on_limit="abort")


def test_abort_on_a_too_fast_command_names_the_cartesian_limit() -> None:
    env = _make(CIRCLE, arm_limits=ABORT)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.array([0.3, 0, 0, 0, 0, 0], np.float32))
    assert terminated and reward == 0.0
    assert info["robot_fault"] == "cartesian_linear_velocity"


def test_abort_on_a_velocity_jump_names_the_acceleration_limit() -> None:
    env = _make(CIRCLE, arm_limits=ABORT)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.array([0, 0, 0, 0, 0, 0.9], np.float32))
    assert terminated and info["robot_fault"] == "cartesian_angular_acceleration"


def test_abort_at_a_joint_limit_names_the_joint() -> None:
    env = _make(CIRCLE, arm_limits=ABORT)
    env.reset(seed=0, options={"initial_pose": [0, 0, 0.1, 0, 0, 0]})
    # Ramp up within the acceleration limit, then keep turning until a joint runs out.
    for i in range(200):
        rate = min(1.0, 0.15 * (i + 1))
        _, _, terminated, _, info = env.step(np.array([0, 0, 0, 0, 0, rate], np.float32))
        if terminated:
            break
    assert terminated
    assert info["robot_fault"].startswith(("joint_position:joint", "joint_velocity:joint"))
    assert info["is_success"] is False


def test_abort_on_a_joint_acceleration_names_the_joint() -> None:
    # A slow arm: the Cartesian ramp is within its limits, the joints' is not.
    slow = ArmLimits(on_limit="abort", max_joint_acceleration=(0.2,) * 7)
    env = _make(CIRCLE, arm_limits=slow)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.array([0.02, 0, 0, 0, 0, 0], np.float32))
    assert terminated and info["robot_fault"].startswith("joint_acceleration:joint")


def test_scale_mode_never_faults() -> None:
    env = _make(CIRCLE)
    _, infos = _rollout(env, np.tile([0.3, 0, 0, 0, 0, 3.0], (20, 1)), [0, 0, 0.1, 0, 0, 0])
    assert all(info["robot_fault"] == "" for info in infos)


# ---------------------------------------------------------------- contacts
def _penetration(env, others: tuple[str, ...]) -> float:
    """Deepest penetration (m) of an arm geom (peg included) into the named geoms/bodies."""
    model, data = env.model, env.data
    deepest = 0.0
    for i in range(data.ncon):
        contact = data.contact[i]
        names = []
        for geom in (contact.geom1, contact.geom2):
            names.append((model.geom(geom).name, model.body(model.geom_bodyid[geom]).name))
        arm = [n for n in names if n[1].startswith("panda/")]
        other = [n for n in names if n[0] in others or n[1] in others]
        if arm and other:
            deepest = max(deepest, -contact.dist)
    return deepest


@pytest.mark.parametrize(
    ("env_id", "start", "command", "obstacle"),
    [
        (CIRCLE, [0.0, 0.0, 0.05, 0, 0, 0], [0, 0, -1.0, 0, 0, 0], ("table",)),
        (PEG, [0.06, 0.0, 0.10, 0, 0, 0], [-1.0, 0, 0, 0, 0, 0], ("obstacle",)),
        (PEG, None, [1.0, 0, 0, 0, 0, 0], ("right_vial",)),
    ],
    ids=["table", "wall", "vial"],
)
def test_the_arm_does_not_push_through(env_id, start, command, obstacle) -> None:
    env = _make(env_id)
    options = None if start is None else {"initial_pose": start}
    env.reset(seed=0, options=options)
    deepest, touched = 0.0, False
    for _ in range(60):
        env.step(np.array(command, np.float32))
        depth = _penetration(env, obstacle)
        touched = touched or env.data.ncon > 0
        deepest = max(deepest, depth)
    assert touched
    assert deepest < 0.002


# ---------------------------------------------------------------- rendering
@pytest.mark.parametrize("env_id", ARM_IDS)
def test_renders_headless_with_the_arm_in_view(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    base = env.unwrapped
    renderer = mujoco.Renderer(base.model, 120, 160)
    try:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(base.data, camera="front")
        geoms = renderer.render()[..., 0]
    finally:
        renderer.close()
    arm_geoms = [
        g
        for g in range(base.model.ngeom)
        if base.model.body(base.model.geom_bodyid[g]).name.startswith("panda/")
    ]
    assert np.isin(geoms, arm_geoms).mean() > 0.02  # the arm covers part of the picture
    env.close()


# ---------------------------------------------------------------- the tasks still work
@pytest.mark.parametrize(
    ("env_id", "reference"), [(PEG, peg_reference), (CIRCLE, circle_reference)]
)
def test_scripted_feasible_reference_succeeds(env_id: str, reference) -> None:
    env = gym.make(env_id)
    policy = TrackingPolicy(reference())
    obs, _ = env.reset(seed=0)
    policy.reset()
    for _ in range(env.spec.max_episode_steps):
        obs, _, terminated, truncated, info = env.step(policy(obs.astype(float)).astype(np.float32))
        if terminated or truncated:
            break
    assert info["is_success"], info
    env.close()


def test_demonstration_mode_observes_the_interface_and_moves_the_arm() -> None:
    env = _make(PEG, mode="demonstration")
    env.reset(seed=0)
    pose = np.array([0.1, 0.02, 0.12, 0.1, -0.1, 0.2], np.float32)
    obs, *_ = env.step(pose)
    assert np.allclose(obs, pose, atol=1e-6)
    tool = env.data.site_xpos[env.model.site("panda/tool").id]
    assert np.linalg.norm(tool - pose[:3]) < 0.002


# ---------------------------------------------------------------- bad input
def test_unreachable_start_pose_is_refused_with_the_distance() -> None:
    env = _make(PEG)
    with pytest.raises(ValueError, match="outside the arm's reach"):
        env.reset(options={"initial_pose": [0.0, -1.2, 0.1, 0, 0, 0]})


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_action_names_the_entry(bad: float) -> None:
    env = _make(CIRCLE)
    env.reset(seed=0)
    action = np.zeros(6, np.float32)
    action[4] = bad
    with pytest.raises(ValueError, match="wy="):
        env.step(action)


def test_wrong_action_shape_is_refused() -> None:
    env = _make(CIRCLE)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        env.step(np.zeros(5, np.float32))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"on_limit": "stop"}, "on_limit"),
        ({"max_joint_velocity": (1.0,) * 6}, "max_joint_velocity"),
        ({"max_joint_torque": (87.0,) * 6 + (-1.0,)}, "max_joint_torque"),
        ({"max_joint_acceleration": (15.0,) * 6 + (np.nan,)}, "max_joint_acceleration"),
        ({"joint_range": ((1.0, -1.0),) * 7}, "joint_range"),
        ({"joint_margin": -0.1}, "joint_margin"),
    ],
)
def test_bad_arm_limits_are_named(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ArmLimits(**kwargs)


def test_arm_limits_must_be_arm_limits() -> None:
    with pytest.raises(TypeError, match="arm_limits must be an ArmLimits"):
        gym.make(CIRCLE, arm_limits=RobotLimits())


def test_arm_limits_round_trip_through_a_dict() -> None:
    limits = ArmLimits(on_limit="abort", joint_range=((-1.0, 1.0),) * 7)
    assert ArmLimits.from_dict(limits.to_dict()) == limits


def test_robot_data_records_what_the_arm_did() -> None:
    from fabco_envs.robot_episodes import robot_data_episodes

    env = _make(PEG)
    unreachable = [0.0, -1.2, 0.1, 0, 0, 0]
    assert not env.reachable(unreachable) and env.reachable(env.initial_pose)
    for episode in robot_data_episodes(PEG, 2, seed=1):
        assert episode.poses.shape == episode.actions.shape and len(episode.poses) > 20
        assert np.all(np.isfinite(episode.poses))
        # The poses are the arm's tool as it moved: steps no longer than its reach allows.
        speed = np.linalg.norm(np.diff(episode.poses[:, :3], axis=0), axis=1) / DT
        assert speed.max() < 2 * RobotLimits().max_linear_speed


def test_robot_data_never_moves_faster_than_the_cartesian_limits() -> None:
    # Random references: translation and rotation together at full speed, where the IK's
    # first-order twist and the tool's actual motion over a step differ most.
    from fabco_envs.robot_episodes import robot_data_episodes

    limits = RobotLimits()
    for episode in robot_data_episodes(CIRCLE, 8, seed=1):
        speed = np.linalg.norm(np.diff(episode.poses[:, :3], axis=0), axis=1) / DT
        assert speed.max() <= 1.05 * limits.max_linear_speed
        rotation = Rotation.from_euler("xyz", episode.poses[:, 3:])
        turn = (rotation[1:] * rotation[:-1].inv()).magnitude() / DT
        assert turn.max() <= 1.05 * limits.max_angular_speed


def test_lerobot_env_config_accepts_the_arm_tasks() -> None:
    from fabco_envs.lerobot_env import FabcoEnv

    assert FabcoEnv(task="PegInsertionArm-v0").gym_id == PEG
    assert FabcoEnv(task="fabco/CircleTracingArm-v0").gym_id == CIRCLE
