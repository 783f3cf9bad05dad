"""``train.py policy`` and every other reader of a dataset run the checks of ``fabco-dataset
validate`` before they read (once per command)."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from fabco_datasets import validation
from fabco_datasets.schema import SIDECAR_PATH
from fabco_datasets.validation import validate_dataset
from fabco_pipelines import dataset_cli, train_cli
from fabco_pipelines.workflows import reference_paths, train_policy_from_dataset

from support.dataset_factory import make_fabco_dataset, write_fabco_dataset

SECOND_FILE = "data/chunk-000/file-001.parquet"


def test_policy_training_refuses_a_sidecar_whose_task_was_edited(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    root = make_fabco_dataset(tmp_path / "peg")
    sidecar = json.loads((root / SIDECAR_PATH).read_text())
    sidecar["task"] = "fabco/CircleTracing-v0"
    (root / SIDECAR_PATH).write_text(json.dumps(sidecar))
    out = tmp_path / "policy"

    with pytest.raises(
        ValueError, match="not a valid FABCO dataset: data/.*: observation.environment_state"
    ):
        train_policy_from_dataset(root, out, epochs=1, progress=False)
    assert train_cli.main(["policy", "--dataset-root", str(root), "--output-dir", str(out)]) == 1
    assert "is not fabco/CircleTracing-v0's target" in capsys.readouterr().err
    assert not out.exists()


def test_policy_training_refuses_labels_that_disagree(tmp_path: Path) -> None:
    root = make_fabco_dataset(tmp_path / "peg")
    sidecar = json.loads((root / SIDECAR_PATH).read_text())
    sidecar["episodes"]["1"]["kappa"] = 0.1
    (root / SIDECAR_PATH).write_text(json.dumps(sidecar))

    with pytest.raises(ValueError, match="weight: not what feasibility, kappa 0.1 and gamma 10"):
        train_policy_from_dataset(root, tmp_path / "policy", epochs=1, progress=False)


@pytest.fixture
def action_dropped(tmp_path: Path) -> Path:
    """Two data files, the second without its ``action`` column (the readers used to fail
    with ``cannot reshape array of size ... into shape (7,6)``)."""
    root = write_fabco_dataset(tmp_path / "demos")
    path = root / SECOND_FILE
    pq.write_table(pq.read_table(path).drop_columns(["action"]), path)
    return root


@pytest.mark.parametrize(
    "command",
    [
        lambda root, out: train_cli.main(
            ["policy", "--dataset-root", str(root), "--output-dir", str(out)]
        ),
        lambda root, out: dataset_cli.main(["inspect", str(root)]),
        lambda root, out: dataset_cli.main(["plot", str(root), "--episode", "0"]),
    ],
    ids=["train.py policy", "fabco-dataset inspect", "fabco-dataset plot"],
)
def test_every_reader_validates_before_it_reads(
    action_dropped: Path, tmp_path: Path, capsys: pytest.CaptureFixture, command
) -> None:
    assert command(action_dropped, tmp_path / "out") == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert f"{SECOND_FILE}: columns listed in meta/info.json are missing: action" in line
    assert "reshape" not in line and not (tmp_path / "out").exists()


def test_the_reference_paths_of_eval_and_suggest_starts_are_validated(action_dropped: Path) -> None:
    with pytest.raises(ValueError, match=f"{SECOND_FILE}: columns .* missing: action"):
        reference_paths(action_dropped)


def test_policy_training_validates_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = write_fabco_dataset(tmp_path / "demos")
    calls = []
    monkeypatch.setattr(
        validation, "validate_dataset", lambda r: calls.append(r) or validate_dataset(r)
    )
    argv = ["policy", "--dataset-root", str(root), "--output-dir", str(tmp_path / "policy")]
    assert train_cli.main([*argv, "--epochs", "1"]) == 0
    assert calls == [root]
