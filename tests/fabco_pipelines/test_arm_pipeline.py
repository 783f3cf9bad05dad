"""The whole pipeline on the v1 (arm) tasks, at a small scale.

What a user relies on: ``train.py dynamics --env fabco/PegInsertionArm-v0`` writes its models and
report from robot data that validate; ``fabco-dataset record`` on v1 takes every demonstrator
(simulated, scripted, replay and LSL) and writes valid labelled datasets; the simulated people
are the v0 people; ``train.py policy`` and ``eval.py`` run on them; ``fabco-study`` accepts the
v1 tasks; ``fabco-preview`` solves them. Real MuJoCo, real lerobot datasets on disk.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import uuid
from pathlib import Path

import numpy as np
import pytest

import fabco_envs
from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.validation import validate_dataset
from fabco_demonstrators.scripted import scripted_demonstration
from fabco_demonstrators.simulated import SimulatedDemonstrator
from fabco_dynamics.models import DynamicsModels
from fabco_envs import peg_insertion
from fabco_envs.preview import preview
from fabco_pipelines import dataset_cli, eval_cli, train_cli
from fabco_study import cli as study_cli
from fabco_study.config import StudyConfig
from fabco_study.report import write_report
from fabco_study.results import collect_results
from fabco_study.runner import run_stages

from support.studies import TINY_STUDY

PEG = fabco_envs.PEG_INSERTION_ARM_ID
CIRCLE = fabco_envs.CIRCLE_TRACING_ARM_ID
SMALL = ["--episodes", "12", "--epochs", "3"]
"""A small `train.py dynamics` (defaults: 200 references, 100 epochs)."""


@pytest.fixture(scope="module")
def arm_dynamics(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``train.py dynamics --env fabco/PegInsertionArm-v0`` at a small scale: its output folder."""
    out = tmp_path_factory.mktemp("arm") / "dynamics"
    assert train_cli.main(["dynamics", "--env", PEG, "--output-dir", str(out), *SMALL]) == 0
    return out


def _record(dynamics: Path, root: Path, demonstrator: str, episodes: int, **flags: str) -> int:
    argv = [
        "record", "--env", PEG, "--condition", flags.pop("condition", "none"),
        "--demonstrator", demonstrator, "--subject", flags.pop("subject", "0"),
        "--episodes", str(episodes), "--dynamics", str(dynamics), "--root", str(root),
    ]  # fmt: skip
    return dataset_cli.main(argv)


def _successes(root: Path) -> list[bool]:
    episodes = read_sidecar(root)["episodes"]
    return [episodes[str(i)]["success"] for i in range(len(episodes))]


def test_train_dynamics_on_v1_writes_models_and_report(arm_dynamics: Path) -> None:
    report = json.loads((arm_dynamics / "report.json").read_text())
    assert report["task"] == PEG and report["episodes"]["test"] >= 1
    assert DynamicsModels.from_pretrained(arm_dynamics).task == PEG
    # The arm's robot data (what the arm did, past the v0 robot's reach box at times) are a
    # valid dataset of the v1 task.
    assert validate_dataset(arm_dynamics / "robot_data") == []
    low, high = fabco_envs.task_spec(PEG).robot_volume(fabco_envs.RobotLimits())
    positions = np.vstack([e["observation.state"][:, :3] for e in load_episodes(
        arm_dynamics / "robot_data")])  # fmt: skip
    assert np.all((positions >= low) & (positions <= high))


def test_the_arm_estimator_scores_leaving_the_workspace_infeasible(arm_dynamics: Path) -> None:
    # The env ends a robot episode where the tool leaves the workspace (its top is 0.23 m),
    # though the arm reaches farther: the estimator follows the env, not the arm's reach.
    models = DynamicsModels.from_pretrained(arm_dynamics)
    start = np.array([0.0, 0.0, 0.12, 0.0, 0.0, 0.0])
    rise = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, 30))
    for top, infeasible in ((0.22, False), (0.26, True)):
        up = start + rise[:, None] * np.array([0.0, 0.0, top - start[2], 0.0, 0.0, 0.0])
        poses = np.vstack([up, np.repeat(up[-1:], 10, axis=0), up[::-1]])
        f_t = models.feasibility(poses).f_t
        past = poses[:, 2] > 0.23
        assert past.any() == infeasible
        if infeasible:
            assert f_t[np.flatnonzero(past[1:])].max() < 0.1
        assert models.kinematics.follow(poses).residual[:, :3].max() < 1e-3  # within reach


def test_simulated_people_are_the_v0_people() -> None:
    for subject in (0, 4):
        arm = SimulatedDemonstrator(PEG, subject, seed=3)
        v0 = SimulatedDemonstrator(peg_insertion.SPEC.env_id, subject, seed=3)
        assert arm.params == v0.params
        np.testing.assert_array_equal(arm.begin(1), v0.begin(1))
        for _ in range(40):
            np.testing.assert_array_equal(arm.next_pose(0.0), v0.next_pose(0.0))


@pytest.mark.slow
def test_record_train_and_evaluate_on_v1(arm_dynamics: Path, tmp_path: Path, capsys) -> None:
    demos = tmp_path / "scripted"
    assert _record(arm_dynamics, demos, "scripted", 3) == 0
    assert validate_dataset(demos) == [] and _successes(demos) == [True, True, True]
    sim = tmp_path / "sim"
    assert _record(arm_dynamics, sim, "sim", 1, condition="visuo-haptic", subject="2") == 0
    assert validate_dataset(sim) == []
    assert read_sidecar(sim)["episodes"]["0"]["condition"] == "visuo-haptic"

    policy = tmp_path / "policy"
    argv = ["policy", "--dataset-root", str(demos), "--output-dir", str(policy), "--epochs", "3"]
    assert train_cli.main(argv) == 0
    assert json.loads((policy / "training.json").read_text())["task"] == PEG
    evaluation = tmp_path / "eval"
    argv = ["--policy", str(policy), "--env", PEG, "--episodes", "1", "--output-dir",
            str(evaluation), "--reference-dataset", str(demos)]  # fmt: skip
    assert eval_cli.main(argv) == 0
    info = json.loads((evaluation / "eval_info.json").read_text())
    assert len(info["per_episode"]) == 1 and "pc_success" in info["aggregated"]
    # A policy of the v1 task is refused on v0 (another robot).
    argv = ["--policy", str(policy), "--env", peg_insertion.SPEC.env_id, "--output-dir",
            str(tmp_path / "eval_v0")]  # fmt: skip
    assert eval_cli.main(argv) == 1
    capsys.readouterr()


def test_record_replayed_demonstrations_on_v1(arm_dynamics: Path, tmp_path: Path) -> None:
    folder = tmp_path / "replay"
    folder.mkdir()
    for i, speed in enumerate([0.1, 0.15]):
        poses = peg_insertion.feasible_reference(speed=speed).sample(20)
        rows = np.column_stack([np.arange(len(poses)) / 20.0, poses])
        np.savetxt(
            folder / f"demo{i}.csv", rows, delimiter=",", header="t,x,y,z,roll,pitch,yaw",
            comments="",
        )  # fmt: skip
    root = tmp_path / "demos"
    assert _record(arm_dynamics, root, f"replay:{folder}", 2) == 0
    assert validate_dataset(root) == [] and _successes(root) == [True, True]
    episodes = load_episodes(root)
    assert all(e["weight"].mean() > 0.9 for e in episodes)
    # Every pose of each file is kept, past the insertion to the pause at the bottom.
    for i, (episode, speed) in enumerate(zip(episodes, [0.1, 0.15], strict=True)):
        poses = peg_insertion.feasible_reference(speed=speed).sample(20)
        np.testing.assert_allclose(episode["observation.state"], poses, atol=1e-6)
        assert read_sidecar(root)["episodes"][str(i)]["success_frame"] < len(poses) - 3


@pytest.mark.slow
def test_record_a_live_lsl_stream_on_v1(arm_dynamics: Path, tmp_path: Path) -> None:
    """A motion-capture outlet in this process streams a scripted demonstration at 100 Hz
    (sender-timestamped, then holding the last pose for 1 s) and stops; the session records
    it at 20 Hz, whole: the demonstration ends with the stream, not at the insertion."""
    pylsl = pytest.importorskip("pylsl")
    poses = scripted_demonstration(PEG, 0, fps=100.0)
    name = f"fabco-arm-test-{uuid.uuid4().hex[:8]}"
    outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "MoCap", 6, 100.0, pylsl.cf_double64, name))
    if not pylsl.resolve_byprop("name", name, 1, 5.0):
        pytest.skip("LSL discovery is blocked in this sandbox")
    stop = threading.Event()

    def push() -> None:
        # A bridge streams all along; the recording starts when the session connects.
        outlet.wait_for_consumers(60.0)
        t0 = pylsl.local_clock()
        for i in range(len(poses) + 100):
            if stop.is_set():
                return
            outlet.push_sample(poses[min(i, len(poses) - 1)].tolist(), t0 + i / 100.0)
            stop.wait(0.01)

    thread = threading.Thread(target=push, daemon=True)
    thread.start()
    try:
        root = tmp_path / "lsl"
        assert _record(arm_dynamics, root, f"lsl:{name}", 1) == 0
    finally:
        stop.set()
        thread.join()
    assert validate_dataset(root) == [] and _successes(root) == [True]
    entry = read_sidecar(root)["episodes"]["0"]
    assert entry["demonstrator"] == f"lsl:{name}"
    recorded = load_episodes(root)[0]["observation.state"]
    assert entry["success_frame"] < len(recorded) - 20  # the hold after the insertion is kept
    assert len(recorded) >= len(poses[::5]) + 15


@pytest.mark.slow
def test_a_tiny_study_runs_on_the_arm(tmp_path: Path) -> None:
    config = dataclasses.replace(TINY_STUDY, tasks=("peg_arm",))
    assert config.demonstrations["peg_arm"] == 2  # the paper task's budget
    ran = run_stages(config, tmp_path, progress=False)
    assert ran == {"dynamics": 1, "sessions": 6, "policies": 15, "evaluations": 15}
    peg = collect_results(config, tmp_path)["tasks"]["peg_arm"]
    assert peg["env_id"] == PEG
    assert peg["success"]["fabco-visuo-haptic"]["paper_pc_success"] == 90.0
    assert set(peg["per_subject"]) == {"0", "1", "2"}
    # The report names the estimator the arm's sessions used, not v0's.
    text = write_report(config, tmp_path).read_text()
    assert "for feedback and labels, the arm's kinematic estimator (peg_arm)" in text


def test_fabco_study_accepts_the_arm_tasks() -> None:
    args = study_cli.build_parser().parse_args(
        ["--tasks", "peg_arm,circle_arm", "--output-dir", "s"]
    )
    assert args.tasks == ("peg_arm", "circle_arm")
    quick = StudyConfig.quick(tasks=args.tasks)
    assert quick.demonstrations["circle_arm"] == quick.demonstrations["circle"]
    assert quick.rollouts["peg_arm"] == quick.rollouts["peg"]


@pytest.mark.parametrize("env_id", [PEG, CIRCLE])
def test_fabco_preview_solves_the_arm_tasks(env_id: str, tmp_path: Path) -> None:
    result = preview(env_id, tmp_path)
    assert result["is_success"] and not result["robot_fault"]
    assert result["image"].read_bytes()[:4] == b"\x89PNG"
