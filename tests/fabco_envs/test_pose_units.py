"""Poses in the wrong units (mm, degrees, ms) are named wherever they enter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fabco_demonstrators.pose_sources import ReplayFileError, ReplaySource
from fabco_dynamics.models import DynamicsModels
from fabco_envs.pose_checks import pose_unit_problems, sample_rate_problem

from support.pose_files import write_csv, write_npz


def slow_yaw_path(n: int = 200, fps: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """A slow, feasible path (m, rad): 0.05 m/s along x, yaw turning at 0.3 rad/s."""
    t = np.arange(n) / fps
    poses = np.zeros((n, 6))
    poses[:, 0] = 0.1 - 0.05 * t
    poses[:, 2] = 0.1
    poses[:, 5] = 0.3 * t
    return t, poses


def test_a_replay_file_with_angles_in_degrees_is_refused(tmp_path: Path) -> None:
    t, poses = slow_yaw_path()
    poses[:, 3:] = np.degrees(poses[:, 3:])
    with pytest.raises(ReplayFileError, match=r"deg\.csv: angles up to .* in degrees\?"):
        ReplaySource(write_csv(tmp_path / "deg.csv", t, poses))


def test_a_replay_file_with_positions_in_mm_is_refused(tmp_path: Path) -> None:
    t, poses = slow_yaw_path()
    poses[:, :3] *= 1000
    with pytest.raises(ReplayFileError, match=r"mm\.npz: positions up to [\d.]+ m .* in mm\?"):
        ReplaySource(write_npz(tmp_path / "mm.npz", t, poses))


def test_a_replay_file_with_time_in_ms_is_refused(tmp_path: Path) -> None:
    t, poses = slow_yaw_path()
    with pytest.raises(ReplayFileError, match=r"ms\.csv: column 't': .*0\.02 Hz.* in ms\?"):
        ReplaySource(write_csv(tmp_path / "ms.csv", t * 1000, poses))


def test_a_replay_file_with_small_mm_moves_is_caught_by_its_speed(tmp_path: Path) -> None:
    t = np.arange(5) / 20
    poses = np.zeros((5, 6))
    poses[:, 0] = np.arange(5) * 1.0  # 1 mm per step near the origin: within 5 "m", 20 "m/s"
    with pytest.raises(ReplayFileError, match=r"4 step\(s\) faster than 5 m/s.*in mm"):
        ReplaySource(write_csv(tmp_path / "fast.csv", t, poses))


def test_a_binary_replay_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "capture.csv"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    with pytest.raises(ReplayFileError, match=r"capture\.csv: not a text CSV file"):
        ReplaySource(path)


def test_a_plausible_replay_file_passes(tmp_path: Path) -> None:
    t, poses = slow_yaw_path()
    (demo,) = ReplaySource(write_csv(tmp_path / "ok.csv", t, poses))
    assert demo.shape == (200, 6)


def test_feasibility_refuses_degrees_and_mm_and_warns_on_impossible_speed() -> None:
    models = DynamicsModels("fabco/PegInsertion-v0")
    _, poses = slow_yaw_path()
    models.feasibility(poses)  # radians and metres: scored
    degrees = poses.copy()
    degrees[:, 3:] = np.degrees(degrees[:, 3:])
    with pytest.raises(ValueError, match=r"angles up to .* in degrees\?"):
        models.feasibility(degrees)
    millimetres = poses.copy()
    millimetres[:, :3] *= 1000
    with pytest.raises(ValueError, match=r"positions up to .* in mm\?"):
        models.feasibility(millimetres)
    jump = poses.copy()
    jump[100:, 0] += 0.5  # 0.5 m in one 50 ms step
    with pytest.warns(UserWarning, match="1 step.* faster than 5 m/s .* from pose 99 to 100"):
        models.feasibility(jump)


def test_the_checks_themselves() -> None:
    _, poses = slow_yaw_path()
    assert pose_unit_problems(poses, 20) == []
    assert sample_rate_problem(np.arange(10) / 240) is None
    assert "above 10000 Hz" in sample_rate_problem(np.arange(10) * 1e-6)
