"""``fabco-dataset training-labels``: what ``train.py policy`` learns by default, as a dataset
that LeRobot loads and trains on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets import LeRobotDataset

import fabco_envs
from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.schema import LABELS_FEATURES, SOURCE_FRAME
from fabco_datasets.validation import validate_dataset
from fabco_pipelines import dataset_cli
from fabco_pipelines.recording import record_session
from fabco_pipelines.workflows import policy_episodes
from fabco_policies.training import train_policy

from support.files import file_hashes

PEG = fabco_envs.PEG_INSERTION_ID


@pytest.fixture(scope="module")
def demos(peg_dynamics_dir: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two demonstrations of a simulated subject without feedback (too fast)."""
    root = tmp_path_factory.mktemp("labels") / "demos"
    record_session(PEG, "none", "sim", subject=1, episodes=2, dynamics=peg_dynamics_dir,
                   root=root, progress=False, figures=False)  # fmt: skip
    return root


@pytest.fixture(scope="module")
def labels(demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("labels") / "demos_labels"
    assert dataset_cli.main(["training-labels", str(demos), "--output-root", str(out)]) == 0
    return out


def test_the_labels_are_a_valid_dataset_lerobot_loads(demos: Path, labels: Path) -> None:
    before = file_hashes(demos)
    assert validate_dataset(labels) == []
    dataset = LeRobotDataset("local/demos_labels", root=labels)
    assert set(LABELS_FEATURES) <= set(dataset.meta.features)
    assert dataset.meta.total_episodes == 2
    sidecar, source = read_sidecar(labels), read_sidecar(demos)
    assert sidecar["kind"] == "labels" and sidecar["task"] == source["task"]
    for i in range(2):
        entry = sidecar["episodes"][str(i)]
        assert entry["source"] == {"root": str(demos), "episode": i}
        assert {k: v for k, v in entry.items() if k != "source"} == source["episodes"][str(i)]
    demonstrated = load_episodes(demos, required=("weight",))
    for episode, shown in zip(load_episodes(labels, required=(SOURCE_FRAME,)), demonstrated,
                              strict=True):  # fmt: skip
        frame = episode[SOURCE_FRAME]
        assert frame[0] == 0 and np.all(np.diff(frame) >= 0)
        steps = np.minimum(frame.astype(int), len(shown["weight"]) - 1)
        np.testing.assert_array_equal(episode["weight"], shown["weight"][steps])
        assert len(frame) > len(shown["weight"])  # too fast: retimed to the robot's speed
    assert file_hashes(demos) == before


def test_learning_the_labels_as_they_are_is_what_train_py_learns(demos: Path, labels: Path) -> None:
    """The trainer on the labels dataset's actions (``labels="idm"``, no lead) gives the
    policy it gives on the demonstrations with its default labels, bit for bit (without FPL:
    this subject's demonstrations are all too fast to keep a weight)."""
    common = {"task": PEG, "epochs": 1, "seed": 0, "progress": False, "fpl": False}
    default, _ = train_policy(policy_episodes(demos), **common)
    relabelled = [
        {"states": e["observation.state"], "actions": e["action"], "weights": e["weight"]}
        for e in load_episodes(labels, required=("action", "weight"))
    ]
    learnt, _ = train_policy(relabelled, labels="idm", label_lead=0.0, **common)
    theirs, ours = default.state_dict(), learnt.state_dict()
    assert theirs.keys() == ours.keys()
    for key in theirs:
        assert torch.equal(theirs[key], ours[key]), key


def test_bad_input_is_one_line_and_writes_nothing(
    demos: Path, labels: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    assert dataset_cli.main(["training-labels", str(demos), "--output-root", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    fresh = tmp_path / "fresh"
    assert dataset_cli.main(["training-labels", str(labels), "--output-root", str(fresh)]) == 1
    err = capsys.readouterr().err.strip()
    assert "not a demonstration dataset" in err and len(err.splitlines()) == 1, err
    assert not fresh.exists() and not list(tmp_path.glob(".fresh*"))
