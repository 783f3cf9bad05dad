"""``train.py dynamics`` on robot data recorded by plain LeRobot: the tool pose (or the
Panda's joint positions) and the commanded twist under named features, written here with
LeRobot's own ``LeRobotDataset`` API, not the toolkit's writer."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

import fabco_envs
from fabco_datasets.episodes import load_episodes
from fabco_datasets.robot_recording import record_robot_data
from fabco_datasets.schema import POSE_NAMES, TWIST_NAMES
from fabco_envs import TrackingPolicy
from fabco_envs.arm import ARM_JOINTS
from fabco_envs.peg_insertion import feasible_reference
from fabco_envs.tasks import task_spec
from fabco_pipelines import train_cli
from fabco_pipelines.lerobot_features import FeatureError
from fabco_pipelines.plain_robot_data import plain_robot_episodes

PEG = fabco_envs.PEG_INSERTION_ID
PEG_ARM = fabco_envs.PEG_INSERTION_ARM_ID


def _vec(names: list[str] | None, n: int) -> dict:
    return {"dtype": "float32", "shape": (n,), "names": names}


def _write_lerobot(root: Path, fps: int, features: dict, episodes: list[dict]) -> Path:
    """A dataset written with LeRobot's own API, as a user's robot recorder writes one."""
    dataset = LeRobotDataset.create(
        "lab/robot", fps=fps, features=features, root=root, use_videos=False
    )
    for frames in episodes:
        for t in range(len(next(iter(frames.values())))):
            frame = {k: np.asarray(v[t], dtype=np.float32) for k, v in frames.items()}
            dataset.add_frame(frame | {"task": "move the tool"})
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture(scope="module")
def fabco_robot_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Twelve episodes of robot data recorded in the peg env by the toolkit."""
    root = tmp_path_factory.mktemp("robot") / "fabco"
    return record_robot_data(PEG, root, episodes=12, seed=3, progress=False)


@pytest.fixture(scope="module")
def plain_robot_data(fabco_robot_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same episodes as a plain LeRobot dataset: the pose inside a longer state (with a
    gripper, components by name) and the twist as ``action``."""
    episodes = [
        {
            "observation.state": np.column_stack(
                [np.zeros(len(e["action"])), e["observation.state"]]
            ),
            "action": e["action"],
        }
        for e in load_episodes(fabco_robot_data)
    ]
    features = {
        "observation.state": _vec(["gripper", *POSE_NAMES], 7),
        "action": _vec(list(TWIST_NAMES), 6),
    }
    root = tmp_path_factory.mktemp("robot") / "plain"
    return _write_lerobot(root, 20, features, episodes)


def test_train_py_trains_the_models_on_plain_lerobot_robot_data(
    fabco_robot_data: Path, plain_robot_data: Path, tmp_path: Path, capsys
) -> None:
    """The models trained on the plain dataset are those trained on the toolkit's recording
    of the same motions, bit for bit."""
    ours, theirs = tmp_path / "from_fabco", tmp_path / "from_plain"
    common = ["dynamics", "--env", PEG, "--epochs", "2", "--seed", "0"]
    assert train_cli.main([*common, "--dataset-root", str(fabco_robot_data),
                           "--output-dir", str(ours)]) == 0  # fmt: skip
    assert train_cli.main([*common, "--dataset-root", str(plain_robot_data),
                           "--output-dir", str(theirs)]) == 0  # fmt: skip
    capsys.readouterr()
    weights = (ours / "model.safetensors").read_bytes()
    assert (theirs / "model.safetensors").read_bytes() == weights
    report = json.loads((theirs / "report.json").read_text())
    assert report["robot_data_features"] == {"pose_key": "observation.state", "twist_key": "action"}
    assert report["errors"] == json.loads((ours / "report.json").read_text())["errors"]


def test_a_faster_recording_is_resampled_to_the_control_rate(
    fabco_robot_data: Path, tmp_path: Path
) -> None:
    """At 40 Hz (poses between the 20 Hz ones, each command held for two frames) the
    episodes read back are the 20 Hz ones."""
    slow = load_episodes(fabco_robot_data)[:3]
    fast = []
    for e in slow:
        poses, actions = e["observation.state"].astype(float), e["action"].astype(float)
        t = np.arange(len(poses))
        half = np.arange(0, len(poses) - 0.5, 0.5)
        unwrapped = np.column_stack([poses[:, :3], np.unwrap(poses[:, 3:], axis=0)])
        between = np.stack([np.interp(half, t, unwrapped[:, d]) for d in range(6)], axis=1)
        between[:, 3:] = np.arctan2(np.sin(between[:, 3:]), np.cos(between[:, 3:]))
        fast.append({"observation.state": between, "action": np.repeat(actions, 2, axis=0)[:-1]})
    root = _write_lerobot(
        tmp_path / "fast", 40, {"observation.state": _vec(None, 6), "action": _vec(None, 6)}, fast
    )
    episodes = plain_robot_episodes(root, task_spec(PEG))
    assert len(episodes) == 3
    for got, e in zip(episodes, slow, strict=True):
        np.testing.assert_allclose(got.poses, e["observation.state"], atol=2e-6)
        np.testing.assert_allclose(got.actions, e["action"], atol=2e-6)


def test_panda_joint_positions_give_the_tool_pose_through_the_arm_model(tmp_path: Path) -> None:
    """The arm tracking the peg's reference in the env, logged as joint positions and
    commanded twists: forward kinematics give the env's own tool poses (``train.py
    dynamics --joint-positions`` trains on what this reads, as on a pose)."""
    env = gym.make(PEG_ARM, reset_noise_scale=0.0)
    base = env.unwrapped
    adr = [base.model.joint(name).qposadr[0] for name in ARM_JOINTS]
    policy = TrackingPolicy(feasible_reference())
    episodes, poses = [], []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        policy.reset()
        joints, commands, tool = [], [], []
        for _ in range(40):
            joints.append(base.data.qpos[adr].copy())
            tool.append(base.pose)
            commands.append(policy(np.asarray(obs, dtype=float)))
            obs, *_ = env.step(commands[-1])
        episodes.append({"observation.state": np.array(joints), "action": np.array(commands)})
        poses.append(np.array(tool))
    env.close()
    features = {"observation.state": _vec(None, 7), "action": _vec(list(TWIST_NAMES), 6)}
    root = _write_lerobot(tmp_path / "panda", 20, features, episodes)
    read = plain_robot_episodes(root, task_spec(PEG_ARM), joint_positions="observation.state")
    for got, tool, logged in zip(read, poses, episodes, strict=True):
        np.testing.assert_allclose(got.poses, tool, atol=2e-5)  # float32 joints
        np.testing.assert_allclose(got.actions, logged["action"], atol=1e-6)


@pytest.mark.parametrize(
    ("edit", "flags", "message"),
    [
        ("none", ["--twist-key", "observation.velocity"], "no feature 'observation.velocity'"),
        ("mm", [], "in mm"),
        ("mm/s", [], "faster than any robot moves"),
        ("7hz", [], "at 7 Hz, below fabco/PegInsertion-v0's control rate of 20 Hz"),
        ("none", ["--joint-positions", "observation.state"], "needs an arm task"),
        ("fabco", ["--pose-key", "observation.state"], "it is FABCO robot data"),
    ],
)
def test_bad_robot_data_is_one_line_and_writes_nothing(
    fabco_robot_data: Path, tmp_path: Path, capsys, edit: str, flags: list[str], message: str
) -> None:
    if edit == "fabco":
        source = fabco_robot_data
    else:
        e = load_episodes(fabco_robot_data)[0]
        poses, actions = e["observation.state"].copy(), e["action"].copy()
        if edit == "mm":
            poses[:, :3] *= 1000.0
        if edit == "mm/s":
            actions[:, :3] *= 1000.0
        features = {"observation.state": _vec(list(POSE_NAMES), 6), "action": _vec(None, 6)}
        fps = 7 if edit == "7hz" else 20
        source = _write_lerobot(
            tmp_path / "src", fps, features, [{"observation.state": poses, "action": actions}]
        )
    out = tmp_path / "models"
    argv = ["dynamics", "--env", PEG, "--dataset-root", str(source), "--output-dir", str(out),
            *flags]  # fmt: skip
    capsys.readouterr()  # what LeRobot printed while writing the source
    assert train_cli.main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_a_missing_pose_feature_is_named(plain_robot_data: Path) -> None:
    with pytest.raises(FeatureError, match="no feature 'observation.pose'"):
        plain_robot_episodes(plain_robot_data, task_spec(PEG), pose_key="observation.pose")
