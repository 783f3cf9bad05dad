"""Every FABCO command line exits 0 on success, 1 on a runtime failure (one line on stderr,
no traceback unless ``--debug`` or ``FABCO_DEBUG=1``) and 2 on a usage error."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import fabco_envs
from fabco_pipelines import dataset_cli, eval_cli, preview_cli, train_cli
from fabco_study import cli as study_cli

from support.dataset_factory import make_fabco_dataset, make_plain_dataset

PEG = "fabco/PegInsertion-v0"
CIRCLE = "fabco/CircleTracing-v0"


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> dict[str, Path]:
    """A tiny labelled demonstration dataset and a plain LeRobot dataset (no sidecar)."""
    base = tmp_path_factory.mktemp("cli")
    return {
        "demos": make_fabco_dataset(base / "demos", lengths=(12, 9)),
        "plain": make_plain_dataset(base / "plain"),
    }


@pytest.fixture(scope="module")
def policy_dir(datasets, tmp_path_factory) -> Path:
    """A policy trained for one epoch by ``train.py policy`` (the exit-0 run of fabco-train)."""
    out = tmp_path_factory.mktemp("cli") / "policy"
    argv = ["policy", "--dataset-root", str(datasets["demos"]), "--output-dir", str(out)]
    assert train_cli.main([*argv, "--epochs", "1"]) == 0
    return out


def _run(main, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(argv)
    return code, capsys.readouterr().err


def _one_line_failure(err: str, prog: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), err
    assert "Traceback" not in err


def test_fabco_dataset_exit_codes(datasets, capsys) -> None:
    assert _run(dataset_cli.main, ["validate", str(datasets["demos"])], capsys)[0] == 0
    code, err = _run(dataset_cli.main, ["inspect", str(datasets["plain"])], capsys)
    assert code == 1
    _one_line_failure(err, "fabco-dataset inspect")
    assert _run(dataset_cli.main, ["inspect"], capsys)[0] == 2  # ROOT missing


def test_fabco_train_exit_codes(datasets, policy_dir, tmp_path, capsys) -> None:
    assert (policy_dir / "model.safetensors").is_file()  # exit 0: the fixture's run
    argv = ["policy", "--dataset-root", str(datasets["plain"]), "--output-dir", "unused"]
    code, err = _run(train_cli.main, argv, capsys)
    assert code == 1
    _one_line_failure(err, "train.py policy")
    assert "no FABCO sidecar" in err
    bad_episodes = ["policy", "--dataset-root", ".", "--output-dir", ".", "--episodes", "1,x"]
    for argv in (["dynamics", "--output-dir", "out"], bad_episodes):  # no --env; bad list
        assert _run(train_cli.main, argv, capsys)[0] == 2
    out = tmp_path / "dynamics"
    not_a_folder = tmp_path / "robot_data.txt"
    not_a_folder.write_text("not a dataset")
    argv = ["dynamics", "--env", PEG, "--output-dir", str(out), "--dataset-root", str(not_a_folder)]
    code, err = _run(train_cli.main, argv, capsys)
    assert code == 1
    _one_line_failure(err, "train.py dynamics")
    assert "is a file" in err
    assert not out.exists()  # refused before any robot data are recorded


def test_fabco_eval_exit_codes(datasets, policy_dir, tmp_path, capsys) -> None:
    argv = ["--policy", str(policy_dir), "--episodes", "1", "--output-dir", str(tmp_path)]
    assert _run(eval_cli.main, [*argv, "--env", PEG], capsys)[0] == 0
    assert (tmp_path / "eval_info.json").is_file()
    code, err = _run(eval_cli.main, [*argv, "--env", CIRCLE], capsys)  # a policy for peg
    assert code == 1
    _one_line_failure(err, "eval.py")
    assert _run(eval_cli.main, [*argv, "--env", "fabco/Nothing-v0"], capsys)[0] == 2


def test_fabco_study_exit_codes(tmp_path, capsys, monkeypatch) -> None:
    # Exit 0 of a real study takes minutes (tests/fabco_study/test_study.py runs one); here: --help.
    assert study_cli.main(["--help"]) == 0
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    argv = ["--quick", "--tasks", "peg", "--output-dir", str(tmp_path), "--executor", "ray"]
    argv.append("--no-progress")
    code, err = _run(study_cli.main, argv, capsys)
    assert code == 1
    _one_line_failure(err, "fabco-study")
    assert _run(study_cli.main, ["--tasks", "nope", "--output-dir", str(tmp_path)], capsys)[0] == 2
    bad_model = ["--subject-model", "psychic", "--output-dir", str(tmp_path)]
    assert _run(study_cli.main, bad_model, capsys)[0] == 2
    wide = ["--quick", "--rollout-start-noise", "0.01", "--output-dir", str(tmp_path / "w")]
    code, err = _run(study_cli.main, wide, capsys)
    assert code == 1 and "rollout_start_noise" in err
    _one_line_failure(err, "fabco-study")


def test_fabco_preview_exit_codes(tmp_path, capsys) -> None:
    out = tmp_path / "preview"
    assert _run(preview_cli.main, ["--output-dir", str(out)], capsys)[0] == 0
    # One image per registered task (the shipped two, and any a test registered).
    expected = {f"{env_id.split('/')[-1]}.png" for env_id in fabco_envs.task_ids()}
    assert {"CircleTracing-v0.png", "PegInsertion-v0.png"} <= expected
    assert {p.name for p in out.iterdir()} == expected
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    code, err = _run(preview_cli.main, ["--output-dir", str(blocked / "sub")], capsys)
    assert code == 1
    _one_line_failure(err, "fabco-preview")
    assert _run(preview_cli.main, ["--seed", "x"], capsys)[0] == 2


def test_debug_flag_or_variable_prints_the_traceback(datasets, capsys, monkeypatch) -> None:
    argv = ["inspect", str(datasets["plain"])]
    for debug_argv in (["--debug", *argv], [*argv, "--debug"]):
        code, err = _run(dataset_cli.main, debug_argv, capsys)
        assert code == 1 and "Traceback (most recent call last)" in err
        assert err.strip().splitlines()[-1].startswith("fabco-dataset inspect: error: ")
    monkeypatch.setenv("FABCO_DEBUG", "1")
    code, err = _run(dataset_cli.main, argv, capsys)
    assert code == 1 and "Traceback (most recent call last)" in err
