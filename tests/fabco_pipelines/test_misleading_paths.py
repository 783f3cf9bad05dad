"""Paths that do not exist, cannot be written or hold garbage are named before any work."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fabco_hub.models import load_model
from fabco_pipelines import dataset_cli, eval_cli, train_cli
from fabco_pipelines.cli_support import check_output_dir
from fabco_pipelines.workflows import train_dynamics_models
from fabco_policies.policy import ChunkingPolicy

from support.dataset_factory import make_fabco_dataset

PEG = "fabco/PegInsertion-v0"


def test_a_missing_local_policy_folder_is_reported_before_any_hub_lookup(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    for missing in ("out/pol_pegg", "./pol", str(tmp_path / "nothing"), "a/b/c"):
        with pytest.raises(FileNotFoundError, match=f"{missing}: no such folder"):
            load_model(ChunkingPolicy, missing)
    with pytest.raises(FileNotFoundError, match="no such folder"):
        load_model(ChunkingPolicy, Path("pol"))
    assert eval_cli.main(["--policy", "out/pol_pegg", "--env", PEG, "--output-dir", "ev"]) == 1
    assert "out/pol_pegg: no such folder" in capsys.readouterr().err


def test_output_paths_that_are_files_or_read_only_are_refused_before_work(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    with pytest.raises(ValueError, match="--output-dir .*taken is a file"):
        train_dynamics_models(PEG, a_file, episodes=1, epochs=1, progress=False)
    assert train_cli.main(["dynamics", "--env", PEG, "--output-dir", str(a_file)]) == 1
    assert "taken is a file" in capsys.readouterr().err
    with pytest.raises(ValueError, match="taken/sub: .*taken is a file"):
        check_output_dir(a_file / "sub")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        with pytest.raises(ValueError, match="locked/policy is not writable"):
            check_output_dir(locked / "policy", "--output-dir")
    finally:
        locked.chmod(0o755)


def test_an_empty_dataset_root_gets_the_robot_data(tmp_path: Path) -> None:
    root = tmp_path / "robot"
    root.mkdir()
    run = train_dynamics_models(
        PEG, tmp_path / "models", episodes=4, epochs=1, dataset_root=root, progress=False
    )
    assert (root / "meta" / "info.json").is_file() and run.output_dir.is_dir()


@pytest.mark.parametrize(
    "argv",
    [
        ["dynamics", "--env", PEG, "--output-dir", "o", "--episodes", "-3"],
        ["policy", "--dataset-root", "d", "--output-dir", "o", "--epochs", "0"],
    ],
)
def test_non_positive_counts_are_usage_errors_naming_the_value(
    argv: list[str], capsys: pytest.CaptureFixture
) -> None:
    assert train_cli.main(argv) == 2
    assert f"must be an integer >= 1, got {argv[-1]}" in capsys.readouterr().err


def test_eval_and_record_episode_counts_are_checked(capsys: pytest.CaptureFixture) -> None:
    argv = ["--policy", "p", "--env", PEG, "--output-dir", "o", "--episodes", "-3"]
    assert eval_cli.main(argv) == 2 and "got -3" in capsys.readouterr().err
    argv = ["record", "--env", PEG, "--condition", "none", "--demonstrator", "sim"]
    argv += ["--subject", "0", "--episodes", "-3", "--dynamics", "d", "--root", "r"]
    assert dataset_cli.main(argv) == 2
    assert "--episodes: must be an integer >= 1, got -3" in capsys.readouterr().err


def test_a_garbage_info_json_is_named(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    root = make_fabco_dataset(tmp_path / "demos")
    (root / "meta" / "info.json").write_text("garbage{")
    assert dataset_cli.main(["inspect", str(root)]) == 1
    err = capsys.readouterr().err
    assert "meta/info.json: not valid JSON" in err and str(root) in err
