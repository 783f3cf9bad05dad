"""Policy learning from labelled demonstration datasets, and evaluation on the robot."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from fabco_datasets.episodes import read_sidecar
from fabco_datasets.schema import DEMO_FEATURES
from fabco_demonstrators import scripted
from fabco_envs.metrics import hausdorff_distance
from fabco_pipelines import eval_cli, train_cli
from fabco_pipelines.recording import record_session
from fabco_pipelines.workflows import (
    policy_episodes,
    reference_paths,
    select_episodes,
    train_policy_from_dataset,
)
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.policy import ChunkingPolicy
from fabco_policies.training import NoFeasibleStepsError

from support.dataset_factory import make_sidecar, write_sidecar

PEG = "fabco/PegInsertion-v0"
CIRCLE = "fabco/CircleTracing-v0"


@pytest.fixture(scope="module")
def peg_demos(tmp_path_factory, peg_dynamics_dir) -> Path:
    """A labelled peg dataset of two scripted sessions: subject 0 (4 demos), subject 1 (3)."""
    root = tmp_path_factory.mktemp("policy") / "peg_demos"
    for subject, episodes in ((0, 4), (1, 3)):
        record_session(
            PEG,
            "none",
            "scripted",
            subject=subject,
            episodes=episodes,
            dynamics=peg_dynamics_dir,
            root=root,
            seed=subject,
            progress=False,
        )
    return root


def test_scripted_demonstrations_are_seeded_and_succeed_in_demonstration_mode() -> None:
    first = scripted.scripted_demonstrations(PEG, 3, seed=4)
    again = scripted.scripted_demonstration(PEG, 2, seed=4)
    assert np.array_equal(first[2], again)
    assert not np.array_equal(first[0][5:20], first[1][5:20])
    for env_id, demo in ((PEG, first[0]), (CIRCLE, scripted.scripted_demonstration(CIRCLE, 0))):
        env = gym.make(env_id, mode="demonstration", max_episode_steps=1000)
        env.reset(options={"initial_pose": demo[0]})
        for pose in demo[1:]:
            info = env.step(pose)[-1]
        assert info["is_success"], (env_id, info)
        # Over 0.15 s (the sub-mm noise averaged out) inside the robot's speed limit (m/s).
        speed = np.linalg.norm(np.diff(demo[::3, :3], axis=0), axis=1).max() * 20 / 3
        assert speed < 0.25


def test_scripted_demonstrator_records_feasible_sessions(peg_demos: Path) -> None:
    sidecar = read_sidecar(peg_demos)
    assert {e["demonstrator"] for e in sidecar["episodes"].values()} == {"scripted"}
    assert all(e["success"] for e in sidecar["episodes"].values())
    episodes = policy_episodes(peg_demos)
    assert len(episodes) == 7
    weights = np.concatenate([e["weights"] for e in episodes])
    assert weights.mean() > 0.8  # scripted motion is feasible
    assert episodes[0]["states"].shape == episodes[0]["actions"].shape
    assert episodes[0]["states"].shape[1] == 6


def test_first_half_takes_the_first_half_of_each_session(peg_demos: Path) -> None:
    sidecar = read_sidecar(peg_demos)
    # Episodes 0-3 are subject 0's demonstrations 0-3, episodes 4-6 subject 1's 0-2.
    assert select_episodes(sidecar, "first-half") == [0, 1, 4, 5]
    assert select_episodes(sidecar, "all") == list(range(7))
    assert select_episodes(sidecar, [5, 2]) == [2, 5]
    with pytest.raises(ValueError, match=r"no episodes \[9\]"):
        select_episodes(sidecar, [1, 9])
    chosen = [e["episode_index"] for e in policy_episodes(peg_demos, "first-half")]
    assert chosen == [0, 1, 4, 5]


def test_unlabelled_dataset_names_the_missing_columns_and_the_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "poses_only"
    features = {"observation.state": DEMO_FEATURES["observation.state"]}
    dataset = LeRobotDataset.create(
        "local/poses", fps=20, features=features, root=root, use_videos=False
    )
    for pose in scripted.scripted_demonstration(PEG, 0)[:10]:
        dataset.add_frame({"observation.state": pose.astype(np.float32), "task": PEG})
    dataset.save_episode()
    dataset.finalize()
    write_sidecar(root, make_sidecar("demonstrations", 1))
    with pytest.raises(ValueError) as err:
        policy_episodes(root)
    for name in ("action", "feasibility", "weight", "fabco-dataset record"):
        assert name in str(err.value)
    status = train_cli.main(["policy", "--dataset-root", str(root), "--output-dir", str(tmp_path)])
    assert status == 1 and "fabco-dataset record" in capsys.readouterr().err


def test_all_weights_zero_is_refused_before_training(peg_dynamics_dir: str, tmp_path: Path) -> None:
    # kappa = 1: no step is feasible enough (f_t < 1 always), so every weight is zero.
    root = tmp_path / "rejected"
    record_session(
        PEG,
        "none",
        "scripted",
        subject=0,
        episodes=1,
        dynamics=peg_dynamics_dir,
        root=root,
        kappa=1.0,
        progress=False,
    )
    assert not policy_episodes(root)[0]["weights"].any()
    out = tmp_path / "policy"
    with pytest.raises(NoFeasibleStepsError, match="every training weight .* is zero"):
        train_policy_from_dataset(root, out, progress=False)
    assert not out.exists()  # refused before training, nothing written
    run = train_policy_from_dataset(root, out, fpl=False, epochs=1, progress=False)
    assert run.report["fpl"] is False and run.report["rejected_episodes"] == 1


def test_train_then_eval_round_trip_through_the_clis(
    peg_demos: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    policy_dir = tmp_path / "policy"
    status = train_cli.main(
        [
            "policy",
            "--dataset-root",
            str(peg_demos),
            "--output-dir",
            str(policy_dir),
            "--episodes",
            "first-half",
            "--epochs",
            "3",
            "--seed",
            "5",
            "--history",
            "3",
            "--labels",
            "commands",
        ]
    )
    assert status == 0
    printed = capsys.readouterr().out
    assert "4 episodes (first-half)" in printed and "FPL" in printed
    for name in ("config.json", "model.safetensors", "loss.png", "training.json"):
        assert (policy_dir / name).is_file()
    training = json.loads((policy_dir / "training.json").read_text())
    assert training["seed"] == 5 and training["episode_indices"] == [0, 1, 4, 5]
    assert training["fpl"] is True and 0 < training["weight_one_share"] <= 1
    assert training["history"] == 3  # the policy sees its direction of travel
    assert training["labels"] == "commands"  # the retimed demonstrations' commands
    config = json.loads((policy_dir / "config.json").read_text())
    assert config["fabco_class"] == "ChunkingPolicy" and config["history"] == 3

    eval_dir = tmp_path / "eval"
    status = eval_cli.main(
        [
            "--policy",
            str(policy_dir),
            "--env",
            PEG,
            "--episodes",
            "2",
            "--output-dir",
            str(eval_dir),
            "--reference-dataset",
            str(peg_demos),
        ]
    )
    assert status == 0
    printed = capsys.readouterr().out
    assert "pc_success" in printed and "episode   1" in printed
    info = json.loads((eval_dir / "eval_info.json").read_text())
    assert len(info["per_episode"]) == 2
    assert 0.0 <= info["aggregated"]["pc_success"] <= 100.0
    for episode in info["per_episode"]:
        assert episode["success"] == (episode["failure"] is None)
        assert episode["hausdorff"] > 0
    assert (eval_dir / "paths.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in (eval_dir / "episodes").iterdir()) == [
        "episode_000.png",
        "episode_001.png",
    ]

    status = eval_cli.main(
        ["--policy", str(policy_dir), "--env", CIRCLE, "--output-dir", str(eval_dir)]
    )
    assert status == 1 and "CircleTracing" in capsys.readouterr().err


def test_evaluation_refuses_another_task_or_rate(circle_dynamics_dir: str, tmp_path: Path) -> None:
    wrong_task = ChunkingPolicy(task=PEG)
    with pytest.raises(ValueError, match="trained for task 'fabco/PegInsertion-v0'"):
        evaluate_policy(wrong_task, CIRCLE, 1)
    with pytest.raises(ValueError, match="runs at 20 Hz"):  # refused before any evaluation
        ChunkingPolicy(task=CIRCLE, fps=10.0)
    root = tmp_path / "circle_demos"
    record_session(
        CIRCLE,
        "none",
        "scripted",
        subject=0,
        episodes=1,
        dynamics=circle_dynamics_dir,
        root=root,
        progress=False,
    )
    with pytest.raises(ValueError, match="holds demonstrations of 'fabco/CircleTracing-v0'"):
        reference_paths(root, PEG)
    paths = reference_paths(root, CIRCLE)
    assert len(paths) == 1 and paths[0].shape[1] == 3


def test_circle_rollout_is_judged_against_the_demonstrations(circle_dynamics_dir: str) -> None:
    # An untrained policy does not trace five laps: a timeout or a violation, never success.
    policy = ChunkingPolicy(task=CIRCLE)
    demo = scripted.scripted_demonstration(CIRCLE, 0)[:, :3]
    info = evaluate_policy(policy, CIRCLE, 1, seed=3, reference_paths=[demo])
    episode = info["per_episode"][0]
    assert not episode["success"]
    assert episode["failure"] in ("workspace_violation", "timeout")
    path = info["paths"][0]
    assert len(path) == episode["length"] + 1
    assert episode["hausdorff"] == pytest.approx(hausdorff_distance(path, demo))


@pytest.mark.parametrize("figures", [True, False])
def test_rollout_figures_are_drawn_unless_turned_off(tmp_path: Path, figures: bool) -> None:
    policy = ChunkingPolicy(task=PEG)
    info = evaluate_policy(policy, PEG, 2, seed=3, output_dir=tmp_path, figures=figures)
    assert (
        json.loads((tmp_path / "eval_info.json").read_text())["per_episode"] == info["per_episode"]
    )
    pngs = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.png"))
    expected = ["episodes/episode_000.png", "episodes/episode_001.png", "paths.png"]
    assert pngs == (expected if figures else [])
