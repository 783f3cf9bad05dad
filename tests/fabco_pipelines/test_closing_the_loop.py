"""Closing the loop: start-pose files, ``fabco-dataset suggest-starts``, ``record
--start-poses`` (the simulated subject starts there), and the improvement feedback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.feedback_figure import feedback_figure
from fabco_demonstrators.simulated import SimulatedDemonstrator
from fabco_envs.start_poses import read_start_poses, sample_start_poses, write_start_poses
from fabco_envs.tasks import task_spec
from fabco_pipelines.dataset_cli import _session_context, main
from fabco_pipelines.recording import session_trend

from support.dataset_factory import make_fabco_dataset
from support.models import constant_step_models, random_policy

PEG = "fabco/PegInsertion-v0"
CIRCLE = "fabco/CircleTracing-v0"


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("still_models")
    constant_step_models(PEG, np.zeros(6)).save_pretrained(path)
    return path


@pytest.fixture(scope="module")
def policies(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = {}
    for task in (PEG, CIRCLE):
        path = tmp_path_factory.mktemp(task_spec(task).name + "_policy")
        random_policy(task).save_pretrained(path)
        out[task] = path
    return out


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fabco_dataset(tmp_path_factory.mktemp("demos") / "peg")


def test_start_pose_files_round_trip(tmp_path: Path) -> None:
    poses = sample_start_poses(PEG, 3, seed=1)
    for name in ("starts.json", "starts.csv"):
        path = write_start_poses(tmp_path / name, PEG, poses, {"risk": [3, 2, 1]})
        np.testing.assert_allclose(read_start_poses(path, PEG), poses, atol=1e-6)
    assert json.loads((tmp_path / "starts.json").read_text())["task"] == PEG


def test_start_poses_out_of_reach_or_of_another_task_are_refused(tmp_path: Path) -> None:
    poses = sample_start_poses(PEG, 2)
    poses[1, 2] = 0.4  # above the 0.23 m workspace
    path = write_start_poses(tmp_path / "high.json", PEG, poses)
    with pytest.raises(ValueError, match="pose 1 at .* outside fabco/PegInsertion-v0's workspace"):
        read_start_poses(path, PEG)
    path = write_start_poses(tmp_path / "circle.json", CIRCLE, sample_start_poses(CIRCLE, 2))
    with pytest.raises(ValueError, match="for 'fabco/CircleTracing-v0', not"):
        read_start_poses(path, PEG)
    (tmp_path / "bad.csv").write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ValueError, match="header must start with x,y,z"):
        read_start_poses(tmp_path / "bad.csv", PEG)


def test_suggest_starts_writes_json_and_csv(
    tmp_path: Path, models_dir: Path, policies: dict[str, Path], demos: Path, capsys
) -> None:
    args = ["--env", PEG, "--policy", str(policies[PEG]), "--dynamics", str(models_dir)]
    args += ["--demonstrations", str(demos), "--count", "3", "--candidates", "12"]
    assert main(["suggest-starts", *args, "--output", str(tmp_path / "s.json")]) == 0
    document = json.loads((tmp_path / "s.json").read_text())
    assert len(document["start_poses"]) == 3 and len(document["reasons"]) == 3
    assert "wrote 3 start poses" in capsys.readouterr().out
    assert main(["suggest-starts", *args, "--output", str(tmp_path / "s.csv")]) == 0
    np.testing.assert_allclose(
        read_start_poses(tmp_path / "s.csv", PEG), document["start_poses"], atol=1e-6
    )


def test_suggest_starts_bad_input(
    tmp_path: Path, models_dir: Path, policies: dict[str, Path], demos: Path, capsys
) -> None:
    base = ["suggest-starts", "--env", PEG, "--dynamics", str(models_dir)]
    base += ["--demonstrations", str(demos)]
    out = ["--output", str(tmp_path / "s.json")]
    capsys.readouterr()
    assert main([*base, "--policy", str(policies[CIRCLE]), *out]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fabco/CircleTracing-v0" in err
    assert main([*base, "--policy", str(policies[PEG]), "--output", str(tmp_path / "s.txt")]) == 2
    assert ".json or .csv" in capsys.readouterr().err
    missing = ["suggest-starts", "--env", PEG, "--dynamics", str(models_dir)]
    missing += ["--demonstrations", str(tmp_path / "none"), "--policy", str(policies[PEG]), *out]
    assert main(missing) == 2
    assert main([*base, "--policy", str(policies[PEG]), "--count", "0", *out]) == 2
    assert not (tmp_path / "s.json").exists()


def _record_args(root: Path, models_dir: Path, starts: Path, demonstrator: str = "sim") -> list:
    return [
        "record",
        "--env",
        PEG,
        "--condition",
        "visual",
        "--demonstrator",
        demonstrator,
        "--subject",
        "1",
        "--episodes",
        "2",
        "--dynamics",
        str(models_dir),
        "--root",
        str(root),
        "--start-poses",
        str(starts),
    ]


def test_record_bad_start_poses(tmp_path: Path, models_dir: Path, capsys) -> None:
    poses = sample_start_poses(PEG, 2)
    poses[0, 0] = 0.4  # past the workspace's x = 0.25 m
    outside = write_start_poses(tmp_path / "outside.csv", PEG, poses)
    root = tmp_path / "demos"
    capsys.readouterr()
    assert main(_record_args(root, models_dir, outside)) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "out of a person's reach" in err
    assert main(_record_args(root, models_dir, tmp_path / "missing.json")) == 2
    good = write_start_poses(tmp_path / "good.json", PEG, sample_start_poses(PEG, 2))
    assert main(_record_args(root, models_dir, good, demonstrator="scripted")) == 2
    assert "sim and lsl" in capsys.readouterr().err
    assert not root.exists()


def test_record_from_start_poses_starts_there(tmp_path: Path, models_dir: Path, capsys) -> None:
    starts = sample_start_poses(PEG, 2, seed=5)
    path = write_start_poses(tmp_path / "starts.json", PEG, starts)
    root = tmp_path / "demos"
    figures = tmp_path / "figures"
    assert main([*_record_args(root, models_dir, path), "--figures", str(figures)]) == 0
    out = capsys.readouterr().out
    assert "improvement: 2 demonstration(s), too few to tell" in out
    where = ", ".join(f"{v:.3f}" for v in starts[1, :3])
    assert f"start pose 1: ({where}) m" in out and f"started at ({where}) m" in out
    sidecar = read_sidecar(root)
    episodes = load_episodes(root)
    for ep in episodes:
        i = ep["episode_index"]
        start = np.array(sidecar["episodes"][str(i)]["start_pose"])
        np.testing.assert_allclose(start, starts[i])
        # The simulated subject's first pose is the start, up to its tremor (< 2 mm).
        assert np.linalg.norm(ep["observation.state"][0, :3] - starts[i, :3]) < 0.002
    assert sorted(p.name for p in figures.iterdir()) == ["demos_demo000.png", "demos_demo001.png"]
    # ``fabco-dataset plot`` redraws a demonstration with its session's trend and next start.
    by_index = {ep["episode_index"]: ep for ep in episodes}
    previous, next_start = _session_context(sidecar, by_index, 0)
    assert previous == [] and np.allclose(next_start, starts[1])
    previous, next_start = _session_context(sidecar, by_index, 1)
    assert previous == pytest.approx([float(np.mean(by_index[0]["feasibility"]))])
    assert next_start is None
    assert main(["plot", str(root), "--episode", "1", "--output", str(tmp_path / "p.png")]) == 0


def test_simulated_subject_from_a_start_pose_still_inserts() -> None:
    start = np.array([0.1, 0.08, 0.12, 0.0, 0.0, 0.0])
    usual = SimulatedDemonstrator("peg", 2).begin(0)
    again = SimulatedDemonstrator("peg", 2).begin(0, None)
    np.testing.assert_array_equal(usual, again)
    subject = SimulatedDemonstrator("peg", 2)
    poses = [subject.begin(0, start)]
    while (pose := subject.next_pose()) is not None:
        poses.append(pose)
    path = np.array(poses)
    assert np.linalg.norm(path[0, :3] - start[:3]) < 0.002
    assert np.all(np.abs(path[-1, :2] - [-0.15, 0.0]) < 0.0045)  # in the goal vial's bore
    assert path[-1, 2] < 0.03


def test_feedback_figure_shows_the_trend_and_the_next_start() -> None:
    t = np.linspace(0, 1, 30)
    poses = np.column_stack([t * 0.1, t * 0, t * 0.05, 0 * t, 0 * t, 0 * t])
    f_t = np.full(30, 0.8)
    f_td = np.full((30, 6), 0.8)
    plain = feedback_figure(poses, f_t, f_td)
    figure = feedback_figure(
        poses, f_t, f_td, previous_mean_f=[0.5, 0.7], next_start=np.array([0.1, 0, 0.1, 0, 0, 0])
    )
    assert len(figure.axes) == len(plain.axes) + 2
    trend, text = figure.axes[-2], figure.axes[-1]
    np.testing.assert_allclose(trend.lines[0].get_ydata(), [0.5, 0.7, 0.8])
    words = " ".join(t.get_text() for t in text.texts)
    assert "+0.100 against the previous one" in words and "better" in words
    assert "+0.200 against your earlier mean" in words
    labels = [h.get_label() for h in figure.axes[0].collections]
    assert "start the next one here" in labels
    first = feedback_figure(poses, f_t, f_td, previous_mean_f=[])
    assert "the first of the session" in first.axes[-1].texts[0].get_text()


def test_session_trend() -> None:
    assert session_trend([0.5, 0.6, 0.7]).verdict == "improving"
    assert session_trend([0.7, 0.6, 0.5]).verdict == "getting worse"
    assert session_trend([0.6, 0.605, 0.6]).verdict == "steady"
    assert session_trend([0.6, 0.7]).verdict == "too few demonstrations"
    assert "improving — mean f_t 0.500 (first) → 0.700" in session_trend([0.5, 0.6, 0.7]).sentence()
