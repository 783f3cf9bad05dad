"""Model configs are validated at construction and by every loader, naming the field."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from fabco_dynamics.models import DynamicsModels
from fabco_envs import CIRCLE_TRACING_ID, PEG_INSERTION_ID, RENAMED_TASK_IDS, RobotLimits
from fabco_hub.checkpoint import CLASS_KEY
from fabco_hub.models import load_model
from fabco_policies.policy import ChunkingPolicy

from support.models import make_dynamics, make_policy


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"slack": -5}, r"slack must be a relative margin in \[0, 1\], got -5"),
        ({"slack": float("nan")}, "slack must be"),
        ({"fps": 1000}, "fps=1000, but fabco/PegInsertion-v0 runs at 20 Hz"),
        ({"fps": float("inf")}, "fps must be a finite number"),
        ({"idm_hidden": 0}, r"idm_hidden must be an integer in \[1, 4096\], got 0"),
        ({"idm_hidden": 10**7}, r"idm_hidden must be an integer in \[1, 4096\], got 10000000"),
        ({"fdm_hidden": 10**5}, r"fdm_hidden must be an integer in \[1, 4096\]"),
        (
            {"idm_input": "motion", "idm_past": 10**6},
            r"idm_past must be an integer in \[1, 600\]",
        ),
        ({"fps": "20"}, r"fps must be a finite number > 0 \(Hz\), got '20'"),
        ({"robot_limits": "fast"}, "robot_limits must be an object of RobotLimits fields"),
        (
            {"robot_limits": {"max_linear_speed": 100}},
            r"robot_limits.max_linear_speed = 100 m/s is more than .* \(at most 5 m/s",
        ),
        ({"fdm_velocity": "yes"}, "fdm_velocity must be true or false"),
        ({"sigma_reach": float("nan")}, "sigma_reach must be > 0"),
        ({"sigma_limit": 0.002}, "sigma_limit must be two values"),
        ({"operating_box": [[0, 0, 0], [1, 1, np.nan]]}, "operating_box must be"),
    ],
)
def test_dynamics_config_values_are_checked(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DynamicsModels(PEG_INSERTION_ID, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task": CIRCLE_TRACING_ID, "fps": 1000.0}, "runs at 20 Hz"),
        ({"task": "fabco/Juggling-v0"}, "unknown task 'fabco/Juggling-v0'"),
        ({"k": 0}, r"k must be an integer in \[1, 600\], got 0"),
        ({"k": 10**6}, r"k must be an integer in \[1, 600\], got 1000000"),
        ({"hidden": 2.5}, r"hidden must be an integer in \[1, 4096\], got 2.5"),
        ({"hidden": 10**7}, r"hidden must be an integer in \[1, 4096\], got 10000000"),
        ({"history": 10**5}, r"history must be an integer in \[0, 600\]"),
        ({"fps": "20"}, r"fps must be a finite number > 0 \(Hz\), got '20'"),
        ({"robot_limits": "fast"}, "robot_limits must be an object of RobotLimits fields"),
        (
            {"robot_limits": {"max_angular_speed": 180}},
            r"robot_limits.max_angular_speed = 180 rad/s is more than .* \(at most 30 rad/s",
        ),
        ({"newest_first": "no"}, "newest_first must be true or false"),
    ],
)
def test_policy_config_values_are_checked(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ChunkingPolicy(**kwargs)


def _edit_config(folder: Path, edit: Callable[[dict], None]) -> None:
    path = folder / "config.json"
    config = json.loads(path.read_text())
    edit(config)
    path.write_text(json.dumps(config))


MAKERS = {"dynamics": (make_dynamics, DynamicsModels), "policy": (make_policy, ChunkingPolicy)}


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_every_loader_refuses_a_config_without_the_class_tag(kind: str, tmp_path: Path) -> None:
    make, cls = MAKERS[kind]
    make().save_pretrained(tmp_path)
    _edit_config(tmp_path, lambda c: c.pop(CLASS_KEY))
    for load in (cls.from_pretrained, lambda p: load_model(cls, p)):
        with pytest.raises(ValueError, match=f"not a FABCO checkpoint.*{CLASS_KEY}"):
            load(tmp_path)


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_unknown_config_keys_are_refused(kind: str, tmp_path: Path) -> None:
    make, cls = MAKERS[kind]
    make().save_pretrained(tmp_path)
    _edit_config(tmp_path, lambda c: c.update(chunk_size=16))
    for load in (cls.from_pretrained, lambda p: load_model(cls, p)):
        with pytest.raises(ValueError, match=r"key\(s\) \['chunk_size'\] that .* does not take"):
            load(tmp_path)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: c.update(slack=-5), "slack must be"),
        (lambda c: c.update(fps=1000), "runs at 20 Hz"),
        # peg models whose task was edited to the circle: their robot (the saved description
        # names the peg env) is not the circle's, and their robot data lie past its reach
        (lambda c: c.update(task=CIRCLE_TRACING_ID), "trained for another robot: robot env"),
        (
            lambda c: c.update(task=CIRCLE_TRACING_ID, robot=None),
            "operating_box reaches .* past",
        ),
    ],
)
def test_edited_dynamics_configs_do_not_load(
    edit: Callable[[dict], None], message: str, tmp_path: Path, peg_dynamics_dir: str
) -> None:
    folder = tmp_path / "models"
    DynamicsModels.from_pretrained(peg_dynamics_dir).save_pretrained(folder)
    DynamicsModels.from_pretrained(folder)  # loads as saved
    _edit_config(folder, edit)
    for load in (DynamicsModels.from_pretrained, lambda p: load_model(DynamicsModels, p)):
        with pytest.raises(ValueError, match=message):
            load(folder)


def test_edited_policy_rate_does_not_load(tmp_path: Path) -> None:
    make_policy().save_pretrained(tmp_path)
    _edit_config(tmp_path, lambda c: c.update(fps=1000))
    with pytest.raises(ValueError, match=f"invalid config.json: fps=1000, but {PEG_INSERTION_ID}"):
        load_model(ChunkingPolicy, tmp_path)


def _as_saved_before_the_rename(config: dict, old: str) -> None:
    config["task"] = old
    if isinstance(config.get("robot"), dict):
        config["robot"]["env"] = old


@pytest.mark.parametrize("kind", sorted(MAKERS))
@pytest.mark.parametrize(("old", "new"), sorted(RENAMED_TASK_IDS.items()))
def test_a_model_saved_with_an_old_task_id_loads_as_the_renamed_task(
    kind: str, old: str, new: str, tmp_path: Path
) -> None:
    cls = MAKERS[kind][1]
    if cls is DynamicsModels:
        model = DynamicsModels(new, idm_hidden=16, fdm_hidden=8)
    else:
        model = ChunkingPolicy(hidden=16, task=new, robot_limits=RobotLimits().to_dict())
    saved = tmp_path / "saved"
    model.save_pretrained(saved)
    _edit_config(saved, lambda c: _as_saved_before_the_rename(c, old))
    for load in (
        cls.from_pretrained,
        lambda p: load_model(cls, p),
        lambda p: load_model(cls, p, expected_task=new),
    ):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            loaded = load(saved)
        assert loaded.task == new
        assert [w.category for w in caught] == [FutureWarning], [str(w.message) for w in caught]
        assert old in str(caught[0].message) and new in str(caught[0].message)


@pytest.mark.parametrize("kind", sorted(MAKERS))
@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: c.update(fps="20"), "fps must be a finite number > 0 (Hz), got '20'"),
        (
            lambda c: c.update(robot_limits="fast"),
            "robot_limits must be an object of RobotLimits fields, got 'fast'",
        ),
        (
            lambda c: c.update(robot_limits={"max_linear_speed": 100}),
            "robot_limits.max_linear_speed = 100 m/s is more than any robot of the task",
        ),
    ],
)
def test_saved_configs_name_the_bad_field(
    kind: str, edit: Callable[[dict], None], message: str, tmp_path: Path
) -> None:
    make, cls = MAKERS[kind]
    make().save_pretrained(tmp_path)
    _edit_config(tmp_path, edit)
    for load in (cls.from_pretrained, lambda p: load_model(cls, p)):
        with pytest.raises(ValueError) as err:
            load(tmp_path)
        assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("kind", "field", "value", "bound"),
    [
        ("dynamics", "idm_hidden", 10**7, 4096),
        ("policy", "hidden", 10**7, 4096),
        ("policy", "k", 10**6, 600),
    ],
)
def test_oversized_saved_networks_are_refused_before_allocation(
    kind: str, field: str, value: int, bound: int, tmp_path: Path
) -> None:
    make, cls = MAKERS[kind]
    make().save_pretrained(tmp_path)
    _edit_config(tmp_path, lambda c: c.update({field: value}))
    with pytest.raises(
        ValueError, match=rf"{field} must be an integer in \[\d, {bound}\], got {value}"
    ):
        load_model(cls, tmp_path)
