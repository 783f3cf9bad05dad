"""One source of defaults: the config dataclasses, the functions they configure and the CLI
flags agree, and the models' ``config.json`` is their constructor's signature."""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
from unittest.mock import ANY

import pytest

from fabco_datasets.robot_recording import record_robot_data
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import DynamicsTrainingConfig, train_dynamics
from fabco_envs.robot_episodes import RobotDataConfig, robot_data_episodes
from fabco_feasibility.scores import DEFAULT_GAMMA, DEFAULT_KAPPA, DEFAULT_TAU
from fabco_pipelines import dataset_cli, eval_cli, train_cli
from fabco_pipelines.cli_support import add_config_arguments, config_from_args
from fabco_pipelines.recording import SessionConfig, record_session
from fabco_pipelines.workflows import (
    evaluate_policy_dir,
    train_dynamics_models,
    train_policy_from_dataset,
)
from fabco_policies.evaluation import EvaluationConfig, evaluate_policy
from fabco_policies.policy import ChunkingPolicy
from fabco_policies.training import PolicyTrainingConfig, train_policy
from fabco_study.config import StudyConfig

PEG = "fabco/PegInsertion-v0"


def _defaults(function) -> dict[str, object]:
    return {
        name: p.default
        for name, p in inspect.signature(function).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


@pytest.mark.parametrize(
    ("function", "config", "fields"),
    [
        (record_robot_data, RobotDataConfig, None),
        (robot_data_episodes, RobotDataConfig, None),
        (train_dynamics, DynamicsTrainingConfig, None),
        (train_dynamics_models, DynamicsTrainingConfig, ("epochs", "seed")),
        (train_dynamics_models, RobotDataConfig, ("episodes",)),
        (train_policy, PolicyTrainingConfig, None),
        (train_policy_from_dataset, PolicyTrainingConfig, ("fpl", "seed", "epochs", "history")),
        (record_session, SessionConfig, None),
        (evaluate_policy, EvaluationConfig, None),
        (evaluate_policy_dir, EvaluationConfig, None),
    ],
)
def test_function_defaults_are_the_config_defaults(function, config, fields) -> None:
    defaults = _defaults(function)
    for name in fields or [f.name for f in dataclasses.fields(config)]:
        assert defaults[name] == getattr(config(), name), (function.__name__, name)


def test_the_numbers_users_get_by_default() -> None:
    """The defaults a run gets (the README's numbers); unchanged by moving them into configs."""
    dynamics = train_cli.build_parser().parse_args(["dynamics", "--env", PEG, "--output-dir", "o"])
    assert (dynamics.episodes, dynamics.epochs, dynamics.seed) == (200, 100, 0)
    policy = train_cli.build_parser().parse_args(
        ["policy", "--dataset-root", "d", "--output-dir", "o"]
    )
    assert (policy.fpl, policy.epochs, policy.seed, policy.episodes) == (True, 150, 0, "all")
    # The direction of travel, on the demonstrations' commands retimed to the robot's speed.
    assert (policy.history, policy.label_lead, policy.labels) == (3, 0.0, "commands")
    former = ["policy", "--dataset-root", "d", "--output-dir", "o", "--history", "0"]
    former = train_cli.build_parser().parse_args(former + ["--labels", "idm"])
    assert (former.history, former.labels) == (0, "idm")  # the pose alone, the IDM's labels
    no_fpl = ["policy", "--dataset-root", "d", "--output-dir", "o", "--no-fpl"]
    assert train_cli.build_parser().parse_args(no_fpl).fpl is False
    evaluation = eval_cli.build_parser().parse_args(
        ["--policy", "p", "--env", PEG, "--output-dir", "o"]
    )
    assert (evaluation.episodes, evaluation.seed) == (10, 0)
    record = dataset_cli.build_parser().parse_args(
        [
            "record",
            "--env",
            "E",
            "--condition",
            "none",
            "--demonstrator",
            "sim",
            "--subject",
            "0",
            "--episodes",
            "1",
            "--dynamics",
            "D",
            "--root",
            "R",
        ]
    )
    assert config_from_args(SessionConfig, record) == SessionConfig()
    assert (record.kappa, record.gamma, record.tau) == (DEFAULT_KAPPA, DEFAULT_GAMMA, DEFAULT_TAU)
    assert (DEFAULT_KAPPA, DEFAULT_GAMMA, DEFAULT_TAU) == (0.7, 10, 0.7)
    assert record.haptics == "record" and record.seed == 0
    assert (StudyConfig().dynamics_episodes, StudyConfig().dynamics_epochs) == (200, 100)
    trainer = PolicyTrainingConfig()
    assert (trainer.k, trainer.batch_size, trainer.lr, trainer.hidden) == (8, 256, 1e-3, 256)
    dyn = DynamicsTrainingConfig()
    assert (dyn.batch_size, dyn.lr, dyn.idm_hidden, dyn.fdm_hidden) == (512, 2e-3, 128, 64)


def test_network_defaults_have_one_home() -> None:
    model = inspect.signature(DynamicsModels).parameters
    for name in ("idm_hidden", "fdm_hidden", "fdm_velocity"):
        assert getattr(DynamicsTrainingConfig(), name) == model[name].default
    policy = inspect.signature(ChunkingPolicy).parameters
    for name in ("k", "hidden", "newest_first"):
        assert getattr(PolicyTrainingConfig(), name) == policy[name].default


def test_model_config_is_the_constructor_signature(tmp_path) -> None:
    models = DynamicsModels(PEG, sigma_f=[0.01, 0.02, 0.03, 0.1, 0.2, 0.3], fdm_hidden=16)
    assert list(models.config) == list(inspect.signature(DynamicsModels).parameters)
    assert DynamicsModels(**models.config).config == models.config
    models.sigma_f = 0.05  # calibration after construction reaches config.json
    models.save_pretrained(tmp_path / "dynamics")
    saved = json.loads((tmp_path / "dynamics" / "config.json").read_text())
    assert saved == {**models.config, "fabco_class": "DynamicsModels", "fabco_sha256": ANY}
    assert saved["sigma_f"] == [0.05] * 6 and saved["fdm_hidden"] == 16
    policy = ChunkingPolicy(k=4, task=PEG)
    assert list(policy.config) == list(inspect.signature(ChunkingPolicy).parameters)
    assert ChunkingPolicy(**policy.config).config == policy.config


@dataclasses.dataclass(frozen=True)
class _Toy:
    name: str = dataclasses.field(metadata={"help": "required"})
    rate: float = dataclasses.field(default=0.5, metadata={"help": "a share in %"})
    on: bool = dataclasses.field(default=True, metadata={"help": "switch"})
    pair: tuple[float, float] | None = dataclasses.field(
        default=(1.0, 2.0), metadata={"help": "two values"}
    )
    mode: str = dataclasses.field(default="a", metadata={"help": "mode", "choices": ("a", "b")})


def test_flags_from_a_dataclass() -> None:
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, _Toy)
    args = parser.parse_args(["--name", "x", "--no-on", "--pair", "3", "4", "--rate", "0.25"])
    assert config_from_args(_Toy, args) == _Toy("x", 0.25, False, (3.0, 4.0), "a")
    assert config_from_args(_Toy, parser.parse_args(["--name", "y"])) == _Toy("y")
    assert "(default: 0.5)" in parser.format_help() and "a share in %" in parser.format_help()
    for bad in ([], ["--name", "x", "--mode", "c"], ["--name", "x", "--rate", "r"]):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)
    only = argparse.ArgumentParser()
    add_config_arguments(only, _Toy, only=("rate",))
    assert vars(only.parse_args([])) == {"rate": 0.5}


def test_a_field_without_help_is_refused() -> None:
    @dataclasses.dataclass
    class NoHelp:
        value: int = 1

    with pytest.raises(TypeError, match="NoHelp.value has no metadata"):
        add_config_arguments(argparse.ArgumentParser(), NoHelp)
