"""Demonstration sessions: simulated and replayed demonstrators, feedback, LeRobot datasets."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.robot_recording import record_robot_data
from fabco_datasets.validation import validate_dataset
from fabco_demonstrators.pose_sources import DEFAULT_CAPTURE_NOISE
from fabco_demonstrators.simulated import SimulatedDemonstrator
from fabco_dynamics.models import DynamicsModels
from fabco_envs import peg_insertion
from fabco_pipelines.recording import record_session
from fabco_pipelines.workflows import reference_paths

PEG = "fabco/PegInsertion-v0"
CIRCLE = "fabco/CircleTracing-v0"


def _session(root: Path, dynamics: str, condition: str, episodes: int, **kwargs):
    kwargs.setdefault("subject", 2)
    kwargs.setdefault("demonstrator", "sim")
    return record_session(
        kwargs.pop("env_id", PEG),
        condition,
        kwargs.pop("demonstrator"),
        episodes=episodes,
        dynamics=dynamics,
        root=root,
        progress=False,
        **kwargs,
    )


def test_visuo_haptic_session_writes_a_labelled_lerobot_dataset(tmp_path, peg_dynamics_dir):
    root = tmp_path / "demos"
    seen = []
    summaries = _session(root, peg_dynamics_dir, "visuo-haptic", 2, on_demo=seen.append)
    assert seen == summaries and [s.index for s in summaries] == [0, 1]
    dataset = LeRobotDataset("local/demos", root=root)
    assert dataset.meta.total_episodes == 2
    for key in (
        "observation.state",
        "action",
        "feasibility",
        "feasibility.pose",
        "weight",
        "haptic.pwm",
    ):
        assert key in dataset.meta.features
    assert validate_dataset(root) == []
    sidecar = read_sidecar(root)
    entry = sidecar["episodes"]["1"]
    assert entry["condition"] == "visuo-haptic" and entry["subject"] == 2
    assert entry["demonstration_index"] == 1 and entry["dynamics"] == peg_dynamics_dir
    assert entry["tau"] == 0.7 and entry["kappa"] == 0.7 and entry["gamma"] == 10
    assert len(entry["sigma_f"]) == 6 and entry["aggregation"] == "min"
    # The labels are calibrated for the pose source's noise: a simulated subject's tremor.
    subject = SimulatedDemonstrator(PEG, 2)
    assert entry["pose_noise"] == pytest.approx(subject.pose_noise) and entry["pose_noise"] > 0
    models = DynamicsModels.from_pretrained(peg_dynamics_dir)
    np.testing.assert_allclose(entry["sigma_f"], models.at_pose_noise(subject.pose_noise).sigma_f)
    for summary in summaries:
        assert summary.figure is not None and summary.figure.stat().st_size > 10_000
        assert 0.0 <= summary.mean_f <= 1.0 and summary.length > 20
    episode = load_episodes(root)[0]
    pwm, f_t = episode["haptic.pwm"], episode["feasibility"]
    np.testing.assert_allclose(pwm, np.where(1 - f_t >= 0.7, 1 - f_t, 0.0), atol=1e-6)


def test_no_feedback_session_has_no_figures(tmp_path, peg_dynamics_dir):
    summaries = _session(tmp_path / "none", peg_dynamics_dir, "none", 1)
    assert summaries[0].figure is None
    assert not (tmp_path / "figures").exists()


def test_resumed_session_continues_where_it_stopped(tmp_path, peg_dynamics_dir):
    whole = tmp_path / "whole"
    _session(whole, peg_dynamics_dir, "visual", 3)
    parts = tmp_path / "parts"
    _session(parts, peg_dynamics_dir, "visual", 2)
    resumed = _session(parts, peg_dynamics_dir, "visual", 3)
    assert [s.index for s in resumed] == [2]
    a, b = load_episodes(whole), load_episodes(parts)
    assert len(b) == 3
    np.testing.assert_array_equal(a[2]["observation.state"], b[2]["observation.state"])


def test_one_commit_per_session_and_no_figures_give_the_same_dataset(tmp_path, peg_dynamics_dir):
    """What a study cell does (the whole session in one commit, no feedback figures: the
    simulated subject reads its labels) records the demonstrations a per-demonstration
    commit with figures records, in fewer data files."""
    each = tmp_path / "each"
    _session(each, peg_dynamics_dir, "visual", 3)
    batched, seen = tmp_path / "batched" / "demos", []
    summaries = _session(
        batched, peg_dynamics_dir, "visual", 3, figures=False, commit_every=2, on_demo=seen.append
    )
    assert seen == summaries and [s.index for s in summaries] == [0, 1, 2]
    assert all(s.figure is None for s in summaries)
    assert not (tmp_path / "batched" / "figures").exists()
    assert len(list((batched / "data").glob("*/*.parquet"))) == 2  # commits of 2 and 1
    assert validate_dataset(batched) == []
    for a, b in zip(load_episodes(each), load_episodes(batched), strict=True):
        for key in ("observation.state", "action", "feasibility", "weight", "haptic.pwm"):
            np.testing.assert_array_equal(a[key], b[key])
    assert read_sidecar(each)["episodes"] == read_sidecar(batched)["episodes"]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_commit_every_must_be_a_positive_integer(tmp_path, peg_dynamics_dir, bad):
    with pytest.raises(ValueError, match="commit_every"):
        _session(tmp_path / "demos", peg_dynamics_dir, "none", 1, commit_every=bad)
    assert not (tmp_path / "demos").exists()


def test_replayed_demonstrations_from_csv(tmp_path, peg_dynamics_dir):
    folder = tmp_path / "replay"
    folder.mkdir()
    for i, speed in enumerate([0.1, 0.15]):
        poses = peg_insertion.feasible_reference(speed=speed).sample(20)
        t = np.arange(len(poses)) / 20.0
        rows = np.column_stack([t, poses])
        header = "t,x,y,z,roll,pitch,yaw"
        np.savetxt(folder / f"demo{i}.csv", rows, delimiter=",", header=header, comments="")
    summaries = _session(
        tmp_path / "demos", peg_dynamics_dir, "none", 2, demonstrator=f"replay:{folder}"
    )
    assert [s.success for s in summaries] == [True, True]
    # Feasible motion: most steps keep weight 1.
    episodes = load_episodes(tmp_path / "demos")
    assert all(e["weight"].mean() > 0.9 for e in episodes)
    # A replay file's source noise: the motion-capture default, or the one given.
    assert read_sidecar(tmp_path / "demos")["episodes"]["0"]["pose_noise"] == DEFAULT_CAPTURE_NOISE
    _session(
        tmp_path / "told", peg_dynamics_dir, "none", 1, demonstrator=f"replay:{folder}",
        pose_noise=1e-4,
    )  # fmt: skip
    assert read_sidecar(tmp_path / "told")["episodes"]["0"]["pose_noise"] == 1e-4
    with pytest.raises(ValueError, match="pose noise must be a std in m"):
        _session(
            tmp_path / "mm", peg_dynamics_dir, "none", 1, demonstrator="scripted", pose_noise=0.3
        )
    assert not (tmp_path / "mm").exists()


def test_bad_replay_file_names_the_line_and_writes_nothing(tmp_path, peg_dynamics_dir):
    poses = peg_insertion.feasible_reference().sample(20)
    rows = np.column_stack([np.arange(len(poses)) / 20.0, poses])
    rows[5, 3] = np.nan
    bad = tmp_path / "bad.csv"
    np.savetxt(bad, rows, delimiter=",", header="t,x,y,z,roll,pitch,yaw", comments="")
    root = tmp_path / "demos"
    with pytest.raises(ValueError, match="line 7"):
        _session(root, peg_dynamics_dir, "none", 1, demonstrator=f"replay:{bad}")
    assert not root.exists()


def test_existing_dataset_of_another_kind_is_refused(tmp_path, peg_dynamics_dir):
    root = tmp_path / "robot"
    record_robot_data(PEG, root, episodes=1, progress=False)
    before = sorted(p.relative_to(root) for p in root.rglob("*"))
    with pytest.raises(ValueError, match="kind"):
        _session(root, peg_dynamics_dir, "none", 1)
    assert sorted(p.relative_to(root) for p in root.rglob("*")) == before


def test_models_of_another_task_are_refused(tmp_path, peg_dynamics_dir):
    with pytest.raises(ValueError, match="task"):
        _session(tmp_path / "c", peg_dynamics_dir, "none", 1, env_id=CIRCLE)


def test_unknown_condition_and_demonstrator(tmp_path, peg_dynamics_dir):
    with pytest.raises(ValueError, match="condition"):
        _session(tmp_path / "x", peg_dynamics_dir, "smell", 1)
    with pytest.raises(ValueError, match="demonstrator"):
        _session(tmp_path / "x", peg_dynamics_dir, "none", 1, demonstrator="robot")
    with pytest.raises(ValueError, match="subject model"):
        _session(tmp_path / "x", peg_dynamics_dir, "none", 1, demonstrator="sim:psychic")


@pytest.mark.parametrize("model", ["feedback", "oracle"])
def test_circle_demonstrations_improve_with_visual_feedback(tmp_path, circle_dynamics_dir, model):
    kwargs = {"env_id": CIRCLE, "subject": 0, "demonstrator": f"sim:{model}"}
    none = _session(tmp_path / "none", circle_dynamics_dir, "none", 4, **kwargs)
    visual = _session(tmp_path / "visual", circle_dynamics_dir, "visual", 4, **kwargs)
    # Without feedback the natural pace is too fast for the robot; with the figure after
    # each demonstration the subject slows down and the later demonstrations score higher.
    # The oracle computes the pace the limit allows at once; the feedback model, which knows
    # no limit, slows by its own steps (this subject's are small: about 6 % per review).
    assert np.mean([s.mean_f for s in none]) < 0.6
    assert visual[-1].mean_f > visual[0].mean_f + (0.2 if model == "oracle" else 0.0)


def test_a_continued_simulated_subject_keeps_what_it_learnt(tmp_path, circle_dynamics_dir):
    demonstrator = SimulatedDemonstrator(CIRCLE, 0)
    kwargs = {"env_id": CIRCLE, "subject": 0}
    _session(tmp_path / "first", circle_dynamics_dir, "visual", 3, simulated=demonstrator, **kwargs)
    assert demonstrator.preferences["speed"] < demonstrator.params.speed  # slowed down
    continued = _session(
        tmp_path / "next", circle_dynamics_dir, "none", 1, simulated=demonstrator, seed=5, **kwargs
    )
    fresh = _session(tmp_path / "fresh", circle_dynamics_dir, "none", 1, seed=5, **kwargs)
    assert demonstrator.seed == 5
    assert continued[0].length > fresh[0].length  # the same draws, at the slower pace


@pytest.mark.slow
def test_sigkill_mid_recording_keeps_saved_episodes_and_resumes(tmp_path, peg_dynamics_dir):
    root = tmp_path / "demos"
    script = (
        "import os; os.environ.setdefault('MUJOCO_GL', 'egl')\n"
        "from fabco_pipelines.recording import record_session\n"
        f"record_session({PEG!r}, 'haptic', 'sim', subject=0, episodes=50,"
        f" dynamics={peg_dynamics_dir!r}, root=__import__('pathlib').Path({str(root)!r}),"
        " progress=False)\n"
    )
    process = subprocess.Popen([sys.executable, "-c", script], env=os.environ.copy())
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            sidecar = root / "meta" / "fabco.json"
            if sidecar.is_file() and len(json.loads(sidecar.read_text())["episodes"]) >= 2:
                break
            assert process.poll() is None, "the recording ended before it was killed"
            time.sleep(0.05)
        else:
            pytest.fail("no two episodes were saved in time")
        time.sleep(0.3)  # now in the middle of a later episode
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    saved = LeRobotDataset("local/demos", root=root).meta.total_episodes
    assert saved >= 2
    # The kill may land inside a commit whose journal is written: resuming rolls it forward
    # (one more saved demonstration) rather than recording it again.
    wanted = saved + 2
    summaries = _session(root, peg_dynamics_dir, "haptic", wanted, subject=0)
    recorded = [s.index for s in summaries]
    assert recorded in ([saved, saved + 1], [saved + 1])
    assert LeRobotDataset("local/demos", root=root).meta.total_episodes == wanted
    entries = read_sidecar(root)["episodes"]
    assert [entries[str(i)]["demonstration_index"] for i in range(wanted)] == list(range(wanted))
    assert validate_dataset(root) == []


@pytest.mark.parametrize(
    ("env_id", "demonstrator"),
    [(PEG, "replay"), (PEG, "sim"), (CIRCLE, "sim")],
)
def test_a_recording_keeps_the_whole_demonstration(
    tmp_path, peg_dynamics_dir, circle_dynamics_dir, env_id, demonstrator
):
    """Every frame up to the demonstrator's own end is recorded, not cut at the task's
    completion; the sidecar says where completion was (success_frame)."""
    dynamics = peg_dynamics_dir if env_id == PEG else circle_dynamics_dir
    if demonstrator == "replay":
        poses = peg_insertion.feasible_reference(speed=0.12).sample(20)
        rows = np.column_stack([np.arange(len(poses)) / 20.0, poses])
        (tmp_path / "replay").mkdir()
        np.savetxt(tmp_path / "replay" / "demo.csv", rows, delimiter=",",
                   header="t,x,y,z,roll,pitch,yaw", comments="")  # fmt: skip
        demonstrator = f"replay:{tmp_path / 'replay'}"
    root = tmp_path / "demos"
    summary = _session(root, dynamics, "none", 1, env_id=env_id, demonstrator=demonstrator)[0]
    entry = read_sidecar(root)["episodes"]["0"]
    recorded = load_episodes(root)[0]["observation.state"]
    assert summary.success and entry["success"] is True and validate_dataset(root) == []
    assert len(recorded) == summary.length and entry["success_frame"] < len(recorded) - 3
    # A rollout ends at completion: the evaluation's reference path does too.
    (reference,) = reference_paths(root, env_id)
    np.testing.assert_allclose(reference, recorded[: entry["success_frame"] + 1, :3], atol=1e-9)
    if demonstrator.startswith("replay"):
        np.testing.assert_allclose(recorded, poses, atol=1e-6)  # every pose of the file
    if env_id == PEG:  # pushed on past the success depth (30 mm below the rim), at rest
        assert recorded[-1, 2] < recorded[entry["success_frame"], 2] - 0.003
        assert np.linalg.norm(recorded[-1, :3] - recorded[-2, :3]) < 0.002
    else:  # the pen lifted after the fifth lap
        assert recorded[-1, 2] > recorded[entry["success_frame"], 2] + 0.01
