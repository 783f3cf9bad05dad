"""``fabco-dataset score``, ``report`` and ``filter`` on a LeRobot dataset that LeRobot's own
API wrote.

What a LeRobot user relies on: a dataset recorded elsewhere, with the tool pose in a feature
(or the Panda's joint positions), comes back as a new dataset that plain ``LeRobotDataset``
loads, with the feasibility columns beside every feature it had, that ``fabco-dataset
validate`` accepts, whose infeasible episodes score lower; the source is never touched, and
bad input is a one-line error before anything is written.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_tools import merge_datasets, split_dataset

import fabco_envs
from fabco_datasets.episodes import read_sidecar
from fabco_datasets.quality_report import episode_quality, ranked
from fabco_datasets.schema import EPISODE_RECORD, POSE_NAMES, SCORED_FEATURES, SIDECAR_PATH
from fabco_datasets.validation import validate_dataset
from fabco_demonstrators.scripted import scripted_demonstration
from fabco_envs import TrackingPolicy
from fabco_envs.arm import ARM_JOINTS
from fabco_envs.peg_insertion import feasible_reference
from fabco_pipelines import dataset_cli, train_cli
from fabco_pipelines.scoring import ScoringError, score_dataset

from support.files import file_hashes

PEG = fabco_envs.PEG_INSERTION_ID
PEG_ARM = fabco_envs.PEG_INSERTION_ARM_ID
FEASIBLE, INFEASIBLE = (0, 2), (1, 3)
"""Episodes of :func:`_pose_dataset`: scripted demonstrations, and the same ones 5x faster."""


def _write_lerobot(root: Path, fps: int, features: dict, episodes: list[dict]) -> Path:
    """A dataset written with LeRobot's own API (not the toolkit's writer)."""
    dataset = LeRobotDataset.create(
        "elsewhere/demos", fps=fps, features=features, root=root, use_videos=False
    )
    for frames in episodes:
        length = len(next(iter(frames.values())))
        for t in range(length):
            frame = {k: np.asarray(v[t], dtype=np.float32) for k, v in frames.items()}
            dataset.add_frame(frame | {"task": "insert the peg"})
        dataset.save_episode()
    dataset.finalize()
    return root


def _pose_episodes(fps: int = 20, scale: float = 1.0) -> list[dict]:
    """Feasible scripted peg demonstrations and the same paths five times faster (past the
    robot's speed limit), alternating, sampled at ``fps``; positions times ``scale`` (1000:
    in mm)."""
    episodes = []
    for seed in range(2):
        poses = scripted_demonstration(PEG, seed)  # at the env's 20 Hz
        for stride in (1, 5):
            path = poses[::stride]
            if fps != 20:  # the same motion sampled at another rate
                t = np.arange(len(path)) / 20.0
                at = np.arange(0.0, t[-1] + 1e-9, 1.0 / fps)
                path = np.stack([np.interp(at, t, path[:, d]) for d in range(6)], axis=1)
            state = path * np.array([scale] * 3 + [1.0] * 3)
            episodes.append({"observation.state": state, "action": np.zeros((len(path), 2))})
    return episodes


POSE_FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (6,), "names": POSE_NAMES},
    "action": {"dtype": "float32", "shape": (2,), "names": ["gripper", "speed"]},
}


@pytest.fixture(scope="module")
def pose_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write_lerobot(
        tmp_path_factory.mktemp("elsewhere") / "demos", 20, POSE_FEATURES, _pose_episodes()
    )


def test_a_plain_lerobot_dataset_is_scored_into_a_new_one(
    pose_dataset: Path, peg_dynamics_dir: str, tmp_path: Path
) -> None:
    before = file_hashes(pose_dataset)
    out = tmp_path / "scored"
    argv = ["score", "--root", str(pose_dataset), "--dynamics", peg_dynamics_dir,
            "--pose-key", "observation.state", "--output-root", str(out)]  # fmt: skip
    assert dataset_cli.main(argv) == 0
    assert file_hashes(pose_dataset) == before  # the source is never modified
    assert dataset_cli.main(["validate", str(out)]) == 0
    assert validate_dataset(out) == []
    scored = LeRobotDataset("elsewhere/scored", root=out)
    source = LeRobotDataset("elsewhere/demos", root=pose_dataset)
    added = {*SCORED_FEATURES, EPISODE_RECORD}
    assert set(scored.meta.features) == set(source.meta.features) | added
    assert scored.meta.total_episodes == 4 and len(scored) == len(source)
    frame, original = scored[10], source[10]
    for key in ("observation.state", "action"):  # the source's features as they were
        assert np.array_equal(frame[key].numpy(), original[key].numpy())
    np.testing.assert_allclose(frame["fabco.tool_pose"].numpy(), original["observation.state"])
    sidecar = json.loads((out / SIDECAR_PATH).read_text())
    assert sidecar["kind"] == "scored" and sidecar["task"] == PEG
    assert sidecar["tool_pose"] == {"pose_key": "observation.state"}
    mean_f = {}
    for e in range(4):
        rows = scored.hf_dataset.filter(lambda r, e=e: r["episode_index"] == e)
        mean_f[e] = float(np.mean(rows["feasibility"]))
    assert max(mean_f[e] for e in INFEASIBLE) < min(mean_f[e] for e in FEASIBLE)


def test_the_pose_is_taken_by_name_from_a_longer_state(
    peg_dynamics_dir: str, tmp_path: Path
) -> None:
    """A state of seven (pose + gripper) in another order: the six are picked by name."""
    names = ["gripper", "yaw", "pitch", "roll", "z", "y", "x"]
    episodes = []
    for e in _pose_episodes()[:2]:
        pose = e["observation.state"]
        state = np.column_stack([np.zeros(len(pose)), pose[:, ::-1]])
        episodes.append({"observation.state": state})
    features = {"observation.state": {"dtype": "float32", "shape": (7,), "names": names}}
    source = _write_lerobot(tmp_path / "src", 20, features, episodes)
    scored = score_dataset(source, peg_dynamics_dir, tmp_path / "out",
                           pose_key="observation.state")  # fmt: skip
    assert validate_dataset(scored.root) == []
    first = LeRobotDataset("x/out", root=scored.root)[5]
    expected = episodes[0]["observation.state"][5, ::-1][:6].astype(np.float32)
    np.testing.assert_allclose(first["fabco.tool_pose"].numpy(), expected)


def test_a_faster_source_is_resampled_to_the_models_rate(
    peg_dynamics_dir: str, tmp_path: Path
) -> None:
    source = _write_lerobot(tmp_path / "src", 50, POSE_FEATURES, _pose_episodes(fps=50))
    scored = score_dataset(source, peg_dynamics_dir, tmp_path / "out",
                           pose_key="observation.state")  # fmt: skip
    assert scored.resampled and (scored.fps, scored.scored_at_fps) == (50, 20)
    assert validate_dataset(scored.root) == []
    entry = json.loads((scored.root / SIDECAR_PATH).read_text())["episodes"]["0"]
    assert entry["gamma"] == 25  # the 10-step run at 20 Hz, in 50 Hz frames
    assert max(scored.mean_f[e] for e in INFEASIBLE) < min(scored.mean_f[e] for e in FEASIBLE)


@pytest.fixture(scope="module")
def arm_models(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("arm") / "dynamics"
    argv = ["dynamics", "--env", PEG_ARM, "--output-dir", str(out), "--episodes", "12",
            "--epochs", "3"]  # fmt: skip
    assert train_cli.main(argv) == 0
    return out


def test_panda_joint_positions_are_scored_through_the_arm_model(
    arm_models: Path, tmp_path: Path
) -> None:
    """Joint positions of the arm tracking the peg's feasible reference in the env: forward
    kinematics give the env's own tool poses."""
    env = gym.make(PEG_ARM, reset_noise_scale=0.0)
    base = env.unwrapped
    adr = [base.model.joint(name).qposadr[0] for name in ARM_JOINTS]
    policy = TrackingPolicy(feasible_reference())
    obs, _ = env.reset(seed=0)
    policy.reset()
    joints, poses = [], []
    for _ in range(80):
        joints.append(base.data.qpos[adr].copy())
        poses.append(base.pose)
        obs, *_ = env.step(policy(np.asarray(obs, dtype=float)))
    env.close()
    features = {"observation.state": {"dtype": "float32", "shape": (7,), "names": None}}
    source = _write_lerobot(tmp_path / "src", 20, features, [{"observation.state": joints}])
    scored = score_dataset(source, arm_models, tmp_path / "out",
                           joint_positions="observation.state")  # fmt: skip
    assert validate_dataset(scored.root) == []
    tool = np.asarray(LeRobotDataset("x/out", root=scored.root).hf_dataset["fabco.tool_pose"])
    np.testing.assert_allclose(tool, np.array(poses), atol=2e-5)  # float32 joints


@pytest.mark.parametrize(
    ("edit", "flags", "message"),
    [
        ("none", ["--pose-key", "observation.pose"], "no feature 'observation.pose'"),
        ("mm", ["--pose-key", "observation.state"], "in mm"),
        ("none", ["--pose-key", "action"], "action has shape [2]"),
        ("none", ["--joint-positions", "observation.state"], "needs an arm task"),
        ("7hz", ["--pose-key", "observation.state"], "7 Hz, below the dynamics models' 20 Hz"),
    ],
)
def test_bad_input_is_one_line_before_anything_is_written(
    peg_dynamics_dir: str, tmp_path: Path, capsys, edit: str, flags: list[str], message: str
) -> None:
    fps = 7 if edit == "7hz" else 20
    episodes = _pose_episodes(scale=1000.0 if edit == "mm" else 1.0)[:2]
    source = _write_lerobot(tmp_path / "src", fps, POSE_FEATURES, episodes)
    before = file_hashes(source)
    out = tmp_path / "out"
    argv = ["score", "--root", str(source), "--dynamics", peg_dynamics_dir, *flags,
            "--output-root", str(out)]  # fmt: skip
    capsys.readouterr()  # LeRobot's own progress while writing the source
    assert dataset_cli.main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists() and not list(tmp_path.glob(".out*"))
    assert file_hashes(source) == before


def test_a_joint_vector_of_the_wrong_length_is_refused(arm_models: Path, tmp_path: Path) -> None:
    features = {"observation.state": {"dtype": "float32", "shape": (9,), "names": None}}
    source = _write_lerobot(
        tmp_path / "src", 20, features, [{"observation.state": np.zeros((5, 9))}]
    )
    with pytest.raises(ScoringError, match="has shape \\[9\\]; the Panda's arm has 7 joint"):
        score_dataset(source, arm_models, tmp_path / "out", joint_positions="observation.state")
    assert not (tmp_path / "out").exists()


def test_an_existing_output_root_is_a_usage_error(
    pose_dataset: Path, peg_dynamics_dir: str, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    argv = ["score", "--root", str(pose_dataset), "--dynamics", peg_dynamics_dir,
            "--pose-key", "observation.state", "--output-root", str(out)]  # fmt: skip
    assert dataset_cli.main(argv) == 2
    assert "exists" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    with pytest.raises(ScoringError, match="exists"):
        score_dataset(pose_dataset, peg_dynamics_dir, out, pose_key="observation.state")


@pytest.fixture(scope="module")
def scored(pose_dataset: Path, peg_dynamics_dir: str, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("scored") / "demos_scored"
    return score_dataset(pose_dataset, peg_dynamics_dir, out, pose_key="observation.state").root


def test_the_report_ranks_the_infeasible_episodes_first(scored: Path, tmp_path: Path) -> None:
    order = [q.episode for q in ranked(episode_quality(scored))]
    assert set(order[:2]) == set(INFEASIBLE) and set(order[2:]) == set(FEASIBLE)
    fast = episode_quality(scored)[INFEASIBLE[0]]
    assert fast.flagged and fast.peak_speed > fast.speed_limit  # the 5x motion, named
    assert "the robot's 0.25 m/s" in fast.sentence()
    assert dataset_cli.main(["report", str(scored), "--output-dir", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    ranking = [line for line in text.splitlines() if line.startswith("| 1 |")]
    assert ranking and int(ranking[0].split("|")[2]) in INFEASIBLE
    for q in episode_quality(scored):
        drawn = tmp_path / f"episode_{q.episode:04d}.png"
        assert drawn.is_file() == q.flagged
        assert (f"![episode {q.episode}]({drawn.name})" in text) == q.flagged
    assert "Spearman's rho" in text


def test_filter_drops_the_infeasible_episodes_with_lerobots_tool(
    scored: Path, tmp_path: Path, capsys
) -> None:
    before = file_hashes(scored)
    out = tmp_path / "kept"
    assert dataset_cli.main(["filter", str(scored), "--output-root", str(out),
                             "--max-weight-zero-share", "0.2"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert all(f"dropped episode {e}: weight-0 share" in printed for e in INFEASIBLE)
    assert file_hashes(scored) == before
    assert validate_dataset(out) == []
    kept = LeRobotDataset("x/kept", root=out)
    assert kept.meta.total_episodes == len(FEASIBLE)
    sidecar = json.loads((out / SIDECAR_PATH).read_text())
    assert sidecar["filtered_from"]["episodes"] == list(FEASIBLE)
    source = LeRobotDataset("x/s", root=scored)
    for new, old in enumerate(FEASIBLE):  # the kept episodes, re-indexed, as they were
        ours = kept.hf_dataset.filter(lambda r, e=new: r["episode_index"] == e)
        theirs = source.hf_dataset.filter(lambda r, e=old: r["episode_index"] == e)
        assert np.array_equal(np.asarray(ours["feasibility"]), np.asarray(theirs["feasibility"]))


@pytest.mark.parametrize(
    ("flags", "code", "message"),
    [
        ([], 2, "give a rule"),
        (["--min-mean-f", "1.5"], 1, "min_mean_f must be in [0, 1]"),
        (["--min-mean-f", "1.0"], 1, "drops every one of the 4 episodes"),
    ],
)
def test_a_bad_filter_writes_nothing(scored: Path, tmp_path: Path, capsys, flags, code, message):
    out = tmp_path / "kept"
    assert dataset_cli.main(["filter", str(scored), "--output-root", str(out), *flags]) == code
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists() and not list(tmp_path.glob(".kept*"))


def test_validate_checks_a_scored_datasets_scores(scored: Path, tmp_path: Path) -> None:
    """The scores must fit their own parameters: a sidecar edited after scoring is named."""
    copy = tmp_path / "edited"
    shutil.copytree(scored, copy)
    sidecar = json.loads((copy / SIDECAR_PATH).read_text())
    sidecar["episodes"]["1"]["tau"] = 0.05
    del sidecar["episodes"]["2"]["kappa"]
    (copy / SIDECAR_PATH).write_text(json.dumps(sidecar))
    problems = validate_dataset(copy)
    assert any("episode 2: missing kappa" in p for p in problems), problems
    assert any("haptic.pwm: not what feasibility and tau 0.05 give" in p for p in problems)


def test_a_scored_dataset_survives_lerobots_split_and_merge(scored: Path, tmp_path: Path) -> None:
    """LeRobot's own split and merge keep a scored dataset a valid one (the records in the
    ``fabco.episode`` column give back the sidecar they drop)."""
    source = LeRobotDataset("x/s", root=scored, video_backend="pyav")
    parts = split_dataset(source, {"a": [1, 3], "b": [0, 2]}, output_dir=tmp_path / "parts")
    assert all(validate_dataset(part.root) == [] for part in parts.values())
    merged = tmp_path / "merged"
    merge_datasets([parts["b"], parts["a"]], "x/merged", output_dir=merged)
    assert validate_dataset(merged) == []
    entries, merged_entries = read_sidecar(scored)["episodes"], read_sidecar(merged)["episodes"]
    assert [merged_entries[str(i)] for i in range(4)] == [entries[str(i)] for i in (0, 2, 1, 3)]
    assert read_sidecar(merged)["source"] == read_sidecar(scored)["source"]
