"""validate_dataset finds each kind of problem in a (corrupted copy of a) real FABCO dataset."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import fabco_envs
from fabco_datasets.episodes import load_episodes
from fabco_datasets.schema import SIDECAR_PATH
from fabco_datasets.validation import recording_notes, validate_dataset
from fabco_pipelines import dataset_cli

from support.dataset_factory import make_fabco_dataset

DATA = "data/chunk-000/file-000.parquet"
INFO = "meta/info.json"


@pytest.fixture(scope="module")
def templates(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("templates")
    return {
        kind: make_fabco_dataset(base / kind, f"fabco/test-{kind}", kind=kind)
        for kind in ("demonstrations", "robot")
    }


@pytest.fixture
def demo(templates: dict[str, Path], tmp_path: Path) -> Path:
    """A fresh copy of a demonstration dataset with episodes of 12 and 9 frames."""
    root = tmp_path / "demo"
    shutil.copytree(templates["demonstrations"], root)
    return root


def _edit_json(path: Path, edit: Callable[[dict], None]) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _set_column(root: Path, key: str, values: np.ndarray, value_type: pa.DataType) -> None:
    """Replace column ``key`` of the data file by ``values`` (frames,) or (frames, width)."""
    table = pq.read_table(root / DATA)
    if values.ndim == 1:
        column = pa.array(values, type=value_type)
    else:
        flat = pa.array(values.reshape(-1), type=value_type)
        column = pa.FixedSizeListArray.from_arrays(flat, values.shape[1])
    table = table.set_column(table.column_names.index(key), key, column)
    pq.write_table(table, root / DATA)


def _column(root: Path, key: str) -> np.ndarray:
    column = pq.read_table(root / DATA)[key].combine_chunks()
    if pa.types.is_fixed_size_list(column.type):
        return column.flatten().to_numpy().reshape(len(column), -1).copy()
    return column.to_numpy().copy()


@pytest.mark.parametrize("kind", ["demonstrations", "robot"])
def test_a_well_formed_dataset_has_no_problems(templates: dict[str, Path], kind: str) -> None:
    assert validate_dataset(templates[kind]) == []


def test_missing_columns_are_listed(demo: Path) -> None:
    _edit_json(
        demo / INFO, lambda info: [info["features"].pop(k) for k in ("weight", "haptic.pwm")]
    )
    pq.write_table(pq.read_table(demo / DATA).drop_columns(["weight", "haptic.pwm"]), demo / DATA)

    assert validate_dataset(demo) == [
        f"{INFO}: features lack the columns of FABCO demonstrations: weight, haptic.pwm"
    ]


def test_a_column_missing_from_the_data_files(demo: Path) -> None:
    pq.write_table(pq.read_table(demo / DATA).drop_columns(["feasibility"]), demo / DATA)

    assert validate_dataset(demo) == [f"{DATA}: columns listed in {INFO} are missing: feasibility"]


def test_wrong_dtype(demo: Path) -> None:
    _set_column(demo, "feasibility", _column(demo, "feasibility"), pa.float64())
    _edit_json(demo / INFO, lambda info: info["features"]["action"].update(dtype="float64"))

    assert validate_dataset(demo) == [
        f"{INFO}: action: dtype float64, expected float32",
        f"{DATA}: feasibility: data dtype double, expected float32",
    ]


def test_wrong_shape(demo: Path) -> None:
    _set_column(demo, "feasibility.pose", _column(demo, "feasibility.pose")[:, :5], pa.float32())
    _edit_json(demo / INFO, lambda info: info["features"]["feasibility.pose"].update(shape=[5]))

    assert validate_dataset(demo) == [
        f"{INFO}: feasibility.pose: shape [5], expected [6]",
        f"{DATA}: feasibility.pose: 5 value(s) per frame, expected 6",
    ]


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("feasibility", 1.5, "feasibility: outside [0, 1]"),
        ("feasibility.pose", -0.1, "feasibility.pose: outside [0, 1]"),
        ("weight", 0.5, "weight: not in {0, 1}"),
        ("haptic.pwm", 1.2, "haptic.pwm: outside [0, 1]"),
    ],
)
def test_values_out_of_range(demo: Path, key: str, value: float, message: str) -> None:
    values = _column(demo, key)
    values[[15, 16]] = value  # episode 1, frames 3 and 4

    _set_column(demo, key, values, pa.float32())

    width = 1 if values.ndim == 1 else values.shape[1]
    assert validate_dataset(demo) == [
        f"{DATA}: {message}, {2 * width} value(s), first at episode 1, frame 3"
    ]


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_nan_or_inf(demo: Path, value: float) -> None:
    values = _column(demo, "observation.state")
    values[4, 2] = value

    _set_column(demo, "observation.state", values, pa.float32())

    assert validate_dataset(demo) == [
        f"{DATA}: observation.state: NaN or inf, 1 value(s), first at episode 0, frame 4"
    ]


def test_an_episode_shorter_than_two_frames(tmp_path: Path) -> None:
    root = make_fabco_dataset(tmp_path / "short", lengths=(5, 1))

    assert validate_dataset(root) == [
        f"{DATA}: episode_index: episode 1 has 1 frame(s), at least 2 needed"
    ]


def test_timestamps_inconsistent_with_fps(demo: Path) -> None:
    _set_column(demo, "timestamp", _column(demo, "timestamp") * 2.0, pa.float32())

    assert validate_dataset(demo) == [
        f"{DATA}: timestamp of episode {e} steps by 0.1 s, inconsistent with fps 20 "
        "(1/fps = 0.05 s)"
        for e in (0, 1)
    ]


def test_info_totals_must_match_the_data(demo: Path) -> None:
    _edit_json(demo / INFO, lambda info: info.update(total_frames=30, total_episodes=3))

    assert validate_dataset(demo) == [
        f"{INFO}: total_frames 30, the data has 21",
        f"{INFO}: total_episodes 3, the data has 2",
    ]


def test_unreadable_parquet(demo: Path) -> None:
    (demo / DATA).write_bytes(b"not parquet at all")

    (problem,) = validate_dataset(demo)
    assert problem.startswith(f"{DATA}: unreadable parquet")


def test_missing_sidecar(demo: Path) -> None:
    (demo / SIDECAR_PATH).unlink()

    assert validate_dataset(demo) == [f"{SIDECAR_PATH} (FABCO sidecar): missing"]


def _drop_episode(sidecar: dict) -> None:
    del sidecar["episodes"]["1"]


def _add_episode(sidecar: dict) -> None:
    sidecar["episodes"]["7"] = sidecar["episodes"]["0"]


def _episode0(**changes: object) -> Callable[[dict], None]:
    return lambda sidecar: sidecar["episodes"]["0"].update(changes)


def _drop_dynamics(sidecar: dict) -> None:
    del sidecar["episodes"]["0"]["dynamics"]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_drop_episode, "episodes has no entry for dataset episode(s) 1"),
        (_add_episode, "episodes has entries for episode(s) not in the dataset: 7"),
        (lambda s: s.update(fps=30), f"fps 30, {INFO} says 20"),
        (lambda s: s.update(format_version=2), "format_version 2, expected 1"),
        (
            lambda s: s.update(kind="video"),
            "kind 'video', expected one of ['demonstrations', 'labels', 'robot', 'scored']",
        ),
        (
            lambda s: s.update(kind="robot"),
            "kind 'robot', but the dataset has demonstration columns: "
            "feasibility, feasibility.pose, weight, haptic.pwm",
        ),
        (lambda s: s.update(task=""), "task must be a non-empty string (the env id)"),
        (_episode0(kappa=1.5), "episode 0: kappa 1.5 must be in [0, 1]"),
        (_episode0(gamma=0), "episode 0: gamma 0 must be an integer >= 1 (steps)"),
        (
            _episode0(sigma_f=[0.1] * 5),
            "episode 0: sigma_f must be > 0, a scalar or 6 values (one per pose component)",
        ),
        (_drop_dynamics, "episode 0: missing dynamics"),
    ],
)
def test_sidecar_inconsistent_with_the_dataset(
    demo: Path, edit: Callable[[dict], None], message: str
) -> None:
    _edit_json(demo / SIDECAR_PATH, edit)

    problems = validate_dataset(demo)

    assert f"{SIDECAR_PATH}: {message}" in problems
    assert len(problems) == 1 or "kind" in message  # an unknown kind also hides the schema


# ---------------------------------------------------------------- consistency of the labels
def test_weight_must_agree_with_feasibility_kappa_and_gamma(demo: Path) -> None:
    f_t = _column(demo, "feasibility")
    f_t[3] = 0.2  # episode 0, frame 3, weight stays 1
    _set_column(demo, "feasibility", f_t, pa.float32())
    pose = _column(demo, "feasibility.pose")
    pose[3, 0] = 0.2
    _set_column(demo, "feasibility.pose", pose, pa.float32())
    pwm = _column(demo, "haptic.pwm")
    pwm[3] = 1.0 - np.float32(0.2)
    _set_column(demo, "haptic.pwm", pwm, pa.float32())

    assert validate_dataset(demo) == [
        f"{DATA}: weight: not what feasibility, kappa 0.7 and gamma 10 give in 1 frame(s), "
        "first at episode 0, frame 3"
    ]


def test_all_weights_zero_with_feasible_steps_is_a_problem(demo: Path) -> None:
    _set_column(demo, "weight", np.zeros_like(_column(demo, "weight")), pa.float32())

    (problem,) = validate_dataset(demo)
    assert problem.startswith(f"{DATA}: weight: not what feasibility, kappa 0.7 and gamma 10")


def test_a_changed_gamma_makes_the_weights_disagree(demo: Path) -> None:
    # every third step of the factory's episodes is below kappa: gamma 1 rejects them all
    _edit_json(demo / SIDECAR_PATH, lambda s: [e.update(gamma=1) for e in s["episodes"].values()])

    assert validate_dataset(demo)[0].startswith(
        f"{DATA}: weight: not what feasibility, kappa 0.7 and gamma 1"
    )


def test_haptic_pwm_must_agree_with_feasibility_and_tau(demo: Path) -> None:
    _edit_json(demo / SIDECAR_PATH, _episode0(tau=0.1))

    (problem,) = validate_dataset(demo)
    assert problem.startswith(f"{DATA}: haptic.pwm: not what feasibility and tau 0.1 give")
    assert problem.endswith("first at episode 0, frame 0")


def test_feasibility_must_be_the_estimators_aggregate(demo: Path) -> None:
    _edit_json(demo / SIDECAR_PATH, _episode0(estimator="paper", aggregation="mean"))

    (problem,) = validate_dataset(demo)
    assert problem.startswith(
        f"{DATA}: feasibility: not the mean of feasibility.pose (estimator 'paper') in 12 frame(s)"
    )


def test_a_sidecar_whose_task_was_edited_does_not_match_the_data(demo: Path) -> None:
    _edit_json(demo / SIDECAR_PATH, lambda s: s.update(task="fabco/CircleTracing-v0"))

    problems = validate_dataset(demo)
    assert problems[0].startswith(
        f"{DATA}: observation.environment_state (-0.150, 0.000, 0.060) is not "
        "fabco/CircleTracing-v0's "
        "target (0.000, 0.000, 0.000) in 21 frame(s)"
    )
    assert problems[0].endswith("the sidecar's task does not match the data")


def test_an_unknown_task_is_named(demo: Path) -> None:
    _edit_json(demo / SIDECAR_PATH, lambda s: s.update(task="fabco/Juggling-v0"))

    assert validate_dataset(demo) == [
        f"{SIDECAR_PATH}: task 'fabco/Juggling-v0' is not a FABCO task "
        f"({', '.join(sorted(fabco_envs.task_ids()))})"
    ]


def test_fps_other_than_the_tasks_rate(tmp_path: Path) -> None:
    root = make_fabco_dataset(tmp_path / "fast", fps=1000, lengths=(5, 4))

    assert f"{INFO}: fps 1000, but fabco/PegInsertion-v0 runs at 20 Hz" in validate_dataset(root)


def test_states_in_millimetres_are_named(demo: Path) -> None:
    state = _column(demo, "observation.state")
    state[:, :3] *= 1000
    _set_column(demo, "observation.state", state, pa.float32())

    problems = validate_dataset(demo)
    assert problems[0].startswith(
        f"{DATA}: observation.state: positions outside fabco/PegInsertion-v0's observation volume"
    )
    assert "(positions in mm?)" in problems[0]


def test_angles_in_degrees_are_named(demo: Path) -> None:
    state = _column(demo, "observation.state")
    state[:, 3:] = np.degrees(state[:, 3:]) + 30
    _set_column(demo, "observation.state", state, pa.float32())

    assert any(
        p.startswith(f"{DATA}: observation.state: angles outside [-π, π]")
        and p.endswith("(degrees?)")
        for p in validate_dataset(demo)
    )


def test_a_jump_no_one_could_make_is_named(demo: Path) -> None:
    state = _column(demo, "observation.state")
    state[5, 0] += 0.4  # 0.4 m in 50 ms: 8 m/s
    _set_column(demo, "observation.state", state, pa.float32())

    assert validate_dataset(demo) == [
        f"{DATA}: observation.state: steps faster than 5 m/s or 30 rad/s at 20 Hz in "
        "2 frame(s), "
        "first at episode 0, frame 5 (mm, degrees or the wrong fps?)"
    ]


@pytest.mark.parametrize("kind", ["demonstrations", "robot"])
def test_implausible_actions_are_named(
    templates: dict[str, Path], tmp_path: Path, kind: str
) -> None:
    root = tmp_path / kind
    shutil.copytree(templates[kind], root)
    action = _column(root, "action")
    action[7] = 1e6
    _set_column(root, "action", action, pa.float32())

    assert validate_dataset(root) == [
        f"{DATA}: action: twists faster than 5 m/s or 30 rad/s in 1 frame(s), first at "
        "episode 0, "
        "frame 7 (m/s, rad/s expected)"
    ]


def test_robot_data_past_the_reachable_box(templates: dict[str, Path], tmp_path: Path) -> None:
    root = tmp_path / "robot"
    shutil.copytree(templates["robot"], root)
    state = _column(root, "observation.state")
    state[:, 2] -= 0.1  # 100 mm below the table: the robot cannot go there
    _set_column(root, "observation.state", state, pa.float32())

    (problem,) = validate_dataset(root)
    assert problem.startswith(
        f"{DATA}: observation.state: positions outside fabco/PegInsertion-v0's reachable box"
    )


@pytest.mark.parametrize(
    ("frame", "success", "problem"),
    [
        (3, False, "success_frame 3 is set but success is False"),
        (12, True, "success_frame 12 is past the episode's 12 frames"),
        (-1, True, "success_frame -1 must be null or a frame index >= 0"),
        ("3", True, "success_frame '3' must be null or a frame index >= 0"),
        (None, True, "success is true but success_frame is null"),
    ],
)
def test_a_wrong_success_frame_is_named(demo: Path, frame, success, problem) -> None:
    def edit(sidecar: dict) -> None:
        sidecar["episodes"]["0"] |= {"success": success, "success_frame": frame}

    _edit_json(demo / SIDECAR_PATH, edit)
    assert validate_dataset(demo) == [f"{SIDECAR_PATH}: episode 0: {problem}"]


def test_episodes_cut_at_completion_are_noted_not_refused(demo: Path, capsys) -> None:
    """A dataset recorded under the rule that cut a demonstration at completion
    (``docs/decisions/0001``; a completed episode without ``success_frame``) is valid, and
    ``validate`` says it was cut."""

    def edit(sidecar: dict) -> None:
        sidecar["episodes"]["0"] |= {"success": True, "success_frame": 5}
        sidecar["episodes"]["1"] |= {"success": True}
        sidecar["episodes"]["1"].pop("success_frame", None)

    _edit_json(demo / SIDECAR_PATH, edit)
    assert validate_dataset(demo) == []
    (note,) = recording_notes(demo)
    assert "1 of 2 episode(s) (1) end at the task's completion" in note
    assert dataset_cli.main(["validate", str(demo)]) == 0
    assert capsys.readouterr().out.splitlines()[1] == f"note: {note}"
    _edit_json(demo / SIDECAR_PATH, lambda s: s["episodes"]["1"].update(success_frame=4))
    assert recording_notes(demo) == []


def _renumber_episode(root: Path, old: int, new: int) -> None:
    """Give episode ``old`` the index ``new`` in the data, the episodes metadata and the
    sidecar alike (a consistent-looking but gapped dataset)."""
    index = _column(root, "episode_index")
    _set_column(root, "episode_index", np.where(index == old, new, index), pa.int64())
    for path in root.glob("meta/episodes/*/*.parquet"):
        table = pq.read_table(path)
        column = table["episode_index"].to_numpy()
        i = table.column_names.index("episode_index")
        values = pa.array(np.where(column == old, new, column), type=table.schema.field(i).type)
        pq.write_table(table.set_column(i, "episode_index", values), path)
    _edit_json(
        root / SIDECAR_PATH, lambda s: s["episodes"].update({str(new): s["episodes"].pop(str(old))})
    )


def test_an_episode_index_gap_is_refused_not_silently_dropped(demo: Path) -> None:
    _renumber_episode(demo, 1, 3)
    assert validate_dataset(demo) == [
        f"{DATA}: episode_index must count 0 … 1 (LeRobot reads episodes by index), the data "
        "has 0, 3"
    ]
    with pytest.raises(ValueError, match="counts 2 episodes, but the data has no episode 1"):
        load_episodes(demo)


def test_a_dataset_without_its_tasks_file_is_refused(demo: Path) -> None:
    (demo / "meta" / "tasks.parquet").unlink()
    assert validate_dataset(demo) == [
        "meta/tasks.parquet: missing (LeRobotDataset needs it to load the dataset)"
    ]


@pytest.mark.parametrize(
    ("key", "value", "what"),
    [
        ("fps", "20", "a number > 0 (frames per second)"),
        ("fps", 0, "a number > 0 (frames per second)"),
        ("total_episodes", 2.0, "an integer >= 0"),
        ("total_frames", None, "an integer >= 0"),
        ("features", [], "an object keyed by feature name"),
    ],
)
def test_a_mistyped_info_field_is_named_not_a_crash(demo: Path, key, value, what) -> None:
    _edit_json(demo / INFO, lambda info: info.update({key: value}))
    assert validate_dataset(demo) == [f"{INFO}: {key} {value!r} must be {what}"]


# ---------------------------------------------------------------- plausibility of robot limits
@pytest.mark.parametrize("kind", ["demonstrations", "robot"])
@pytest.mark.parametrize(
    ("limits", "message"),
    [
        (
            {"max_linear_speed": 100},
            "robot_limits.max_linear_speed = 100 m/s is more than any robot of the task can "
            "do (at most 5 m/s",
        ),
        ({"lag": 50}, "robot_limits.lag = 50 s is more than any robot of the task can do"),
        ("fast", "robot_limits must be an object of RobotLimits fields, got 'fast'"),
    ],
)
def test_implausible_robot_limits_in_the_sidecar_are_refused(
    templates: dict[str, Path],
    tmp_path: Path,
    kind: str,
    limits: object,
    message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    root = tmp_path / kind
    shutil.copytree(templates[kind], root)
    edited = limits if isinstance(limits, str) else fabco_envs.RobotLimits().to_dict() | limits
    _edit_json(root / SIDECAR_PATH, lambda s: s.update(robot_limits=edited))

    problems = validate_dataset(root)

    assert len(problems) == 1 and problems[0].startswith(f"{SIDECAR_PATH}: {message}"), problems
    capsys.readouterr()
    assert dataset_cli.main(["validate", str(root)]) == 1
    captured = capsys.readouterr()
    assert message in captured.out + captured.err
