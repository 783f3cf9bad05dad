"""A failed ``record`` leaves ``--root`` exactly as it was: absent, or the empty folder it was."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fabco_envs import peg_insertion
from fabco_pipelines import dataset_cli, recording
from fabco_pipelines.recording import record_session

PEG = "fabco/PegInsertion-v0"
HEADER = "t,x,y,z,roll,pitch,yaw"


def _write_replay(path: Path, t: np.ndarray, poses: np.ndarray) -> Path:
    np.savetxt(path, np.column_stack([t, poses]), delimiter=",", header=HEADER, comments="")
    return path


def _record(root: Path, dynamics: str, replay: Path) -> list:
    return record_session(
        PEG,
        "none",
        f"replay:{replay}",
        subject=0,
        episodes=1,
        dynamics=dynamics,
        root=root,
        progress=False,
    )


def test_a_two_row_replay_is_refused_before_anything_is_written(
    tmp_path: Path, peg_dynamics_dir: str
) -> None:
    poses = peg_insertion.feasible_reference().sample(20)[:2]
    replay = _write_replay(tmp_path / "two.csv", np.array([0.0, 0.01]), poses)  # 100 Hz
    root = tmp_path / "demos"

    with pytest.raises(ValueError, match=r"two\.csv: 1 pose\(s\) at 20 Hz"):
        _record(root, peg_dynamics_dir, replay)
    assert not root.exists()
    code = dataset_cli.main(
        [
            "record",
            "--env",
            PEG,
            "--condition",
            "none",
            "--demonstrator",
            f"replay:{replay}",
            "--subject",
            "0",
            "--episodes",
            "1",
            "--dynamics",
            peg_dynamics_dir,
            "--root",
            str(root),
        ]
    )
    assert code == 1 and not root.exists()


def test_a_replay_leaving_the_observation_volume_is_refused_up_front(
    tmp_path: Path, peg_dynamics_dir: str
) -> None:
    poses = peg_insertion.feasible_reference().sample(20)
    # drifting 1.5 m to the side at a walking pace: inside 5 m, outside the volume the env sees
    poses[:, 0] += np.linspace(0.0, 1.5, len(poses))
    replay = _write_replay(tmp_path / "far.csv", np.arange(len(poses)) / 20.0, poses)
    root = tmp_path / "demos"

    with pytest.raises(ValueError, match=r"far\.csv: pose \d+ .* outside .* observation volume"):
        _record(root, peg_dynamics_dir, replay)
    assert not root.exists()


def test_a_replay_longer_than_a_demonstration_may_be_is_refused(
    tmp_path: Path, peg_dynamics_dir: str
) -> None:
    poses = np.tile(peg_insertion.feasible_reference().sample(20)[:1], (700, 1))
    replay = _write_replay(tmp_path / "long.csv", np.arange(700) / 20.0, poses)

    with pytest.raises(ValueError, match=r"long\.csv: 700 poses .* would be cut off"):
        _record(tmp_path / "demos", peg_dynamics_dir, replay)


def test_a_failure_during_the_first_demonstration_restores_the_empty_folder(
    tmp_path: Path, peg_dynamics_dir: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    poses = peg_insertion.feasible_reference().sample(20)
    replay = _write_replay(tmp_path / "ok.csv", np.arange(len(poses)) / 20.0, poses)
    root = tmp_path / "demos"
    root.mkdir()

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("labelling failed (injected)")

    monkeypatch.setattr(recording, "label_demonstration", broken)
    with pytest.raises(RuntimeError, match="injected"):
        _record(root, peg_dynamics_dir, replay)
    assert root.is_dir() and list(root.iterdir()) == []


def test_a_root_linked_to_an_empty_folder_is_followed_and_restored(
    tmp_path: Path, peg_dynamics_dir: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    poses = peg_insertion.feasible_reference().sample(20)
    replay = _write_replay(tmp_path / "ok.csv", np.arange(len(poses)) / 20.0, poses)
    target = tmp_path / "disk" / "demos"
    target.mkdir(parents=True)
    link = tmp_path / "demos"
    link.symlink_to(target)

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("labelling failed (injected)")

    with monkeypatch.context() as patch:
        patch.setattr(recording, "label_demonstration", broken)
        with pytest.raises(RuntimeError, match="injected"):  # not "rmtree on a symbolic link"
            _record(link, peg_dynamics_dir, replay)
    assert link.is_symlink() and target.is_dir() and list(target.iterdir()) == []
    assert len(_record(link, peg_dynamics_dir, replay)) == 1
    assert (target / "meta" / "info.json").is_file() and link.is_symlink()


def test_a_dangling_root_link_is_refused_naming_it(tmp_path: Path, capsys) -> None:
    link = tmp_path / "demos"
    link.symlink_to(tmp_path / "gone")
    with pytest.raises(ValueError, match=f"--root {link} is a symbolic link to .*gone, which"):
        _record(link, "unused", tmp_path / "unused.csv")
    assert not list(tmp_path.glob(".*creating*"))


def test_a_figures_path_that_is_a_file_fails_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    taken = tmp_path / "figures.png"
    taken.write_text("x")
    argv = ["record", "--env", PEG, "--condition", "visual", "--demonstrator", "sim"]
    argv += ["--subject", "0", "--episodes", "1", "--dynamics", "not/loaded"]
    argv += ["--root", str(tmp_path / "demos"), "--figures", str(taken)]
    assert dataset_cli.main(argv) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert f"--figures {taken} is a file, not a folder" in line
    assert not (tmp_path / "demos").exists()
