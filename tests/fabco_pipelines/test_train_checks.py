"""``train.py policy`` runs the dataset checks of ``fabco-dataset validate`` before training."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fabco_datasets.schema import SIDECAR_PATH
from fabco_pipelines import train_cli
from fabco_pipelines.workflows import train_policy_from_dataset

from support.dataset_factory import make_fabco_dataset


def test_policy_training_refuses_a_sidecar_whose_task_was_edited(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    root = make_fabco_dataset(tmp_path / "peg")
    sidecar = json.loads((root / SIDECAR_PATH).read_text())
    sidecar["task"] = "fabco/CircleTracing-v0"
    (root / SIDECAR_PATH).write_text(json.dumps(sidecar))
    out = tmp_path / "policy"

    with pytest.raises(
        ValueError, match="not a valid FABCO dataset: observation.environment_state"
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
