"""Replay files: CSV/NPZ round trips, resampling to the dataset rate, validation errors."""

from __future__ import annotations

import re

import numpy as np
import pytest

from fabco_demonstrators.pose_sources import (
    PoseSource,
    ReplayFileError,
    ReplaySource,
    resample_poses,
    wrap_angle,
)

from support.pose_files import (
    HEADER,
    write_csv,
    write_npz,
)


def trajectory(t: np.ndarray) -> np.ndarray:
    """A smooth (N, 6) pose path whose yaw turns through +-pi."""
    return np.column_stack(
        [
            0.1 * np.sin(t),
            0.05 * t,
            0.2 + 0.02 * np.cos(2 * t),
            0.3 * np.sin(t),
            0.1 * t,
            wrap_angle(3.0 + 2.5 * t),  # 3 rad at t = 0, through pi near t = 0.06
        ]
    )


def csv_text(*rows: str, header: str = HEADER) -> str:
    return "\n".join([header, *rows]) + "\n"


GOOD_ROWS = [f"{0.05 * i:.2f},0,0,0,0,0,0" for i in range(5)]


@pytest.mark.parametrize("writer", [write_csv, write_npz], ids=["csv", "npz"])
def test_round_trip_at_the_dataset_rate(tmp_path, writer):
    t = 3.0 + np.arange(40) / 20.0
    poses = trajectory(t)
    path = writer(tmp_path / f"demo.{writer.__name__[-3:]}", t, poses)
    source = ReplaySource(path, fps=20)
    (demo,) = source.demonstrations()
    assert demo.dtype == np.float64 and demo.shape == (40, 6)
    np.testing.assert_allclose(demo, poses, atol=1e-12)
    assert source.paths == [path]


def test_resampling_mocap_rate_to_dataset_rate(tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(0, 2.0 + 1e-9, 1 / 120) + rng.uniform(-1e-3, 1e-3, 241)  # jittery 120 Hz
    t[0], t[-1] = 0.0, 2.0
    (demo,) = ReplaySource(write_csv(tmp_path / "d.csv", t, trajectory(t)), fps=20)
    grid = np.arange(41) / 20
    assert demo.shape == (41, 6)  # 0 s to 2 s inclusive
    expected = trajectory(grid)
    np.testing.assert_allclose(demo[:, :3], expected[:, :3], atol=1e-5)
    angle_error = wrap_angle(demo[:, 3:] - expected[:, 3:])
    assert np.abs(angle_error).max() < 1e-4  # yaw crosses +-pi without a spurious sweep
    assert np.all((demo[:, 3:] > -np.pi) & (demo[:, 3:] <= np.pi))


def test_angles_interpolate_the_short_way_round():
    poses = np.zeros((2, 6))
    poses[:, 3:] = [[3.0, -3.0, 0.1], [-3.0, 3.0, -0.1]]  # roll and pitch cross +-pi
    out = resample_poses(np.array([0.0, 0.1]), poses, fps=40)
    expected_roll = wrap_angle(3.0 + np.arange(5) * (2 * np.pi - 6.0) / 4)
    np.testing.assert_allclose(wrap_angle(out[:, 3] - expected_roll), 0.0, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(out[:, 4] + expected_roll), 0.0, atol=1e-12)
    np.testing.assert_allclose(out[:, 5], np.linspace(0.1, -0.1, 5), atol=1e-12)


def test_resample_grid_stops_at_the_last_sample():
    t = np.array([10.0, 10.5, 11.04])
    out = resample_poses(t, np.zeros((3, 6)), fps=4)
    assert out.shape == (5, 6)  # 10.0, 10.25, 10.5, 10.75, 11.0


def test_wrap_angle_range():
    np.testing.assert_allclose(
        wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.5, -4.0])),
        [np.pi, np.pi, np.pi, 0.5, -4.0 + 2 * np.pi],
    )


def test_folder_is_several_demonstrations_sorted_by_name(tmp_path):
    t = np.arange(10) / 20.0
    write_npz(tmp_path / "b.npz", t, trajectory(t) + 2.0)
    write_csv(tmp_path / "a.csv", t, trajectory(t) + 1.0)
    write_csv(tmp_path / "c.csv", t[:5], trajectory(t[:5]) + 3.0)
    (tmp_path / "notes.txt").write_text("not a demonstration")
    source = ReplaySource(tmp_path)
    assert isinstance(source, PoseSource)
    assert [p.name for p in source.paths] == ["a.csv", "b.npz", "c.csv"]
    assert len(source) == 3
    demos = list(source)
    assert [d.shape[0] for d in demos] == [10, 10, 5]
    np.testing.assert_allclose([d[0, 0] for d in demos], [1.0, 2.0, 3.0])


def test_demonstrations_are_copies(tmp_path):
    source = ReplaySource(write_csv(tmp_path / "d.csv", np.arange(3) / 20, np.zeros((3, 6))))
    source.demonstrations()[0][:] = 99.0
    assert np.all(source.demonstrations()[0] == 0.0)


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        (csv_text(*GOOD_ROWS[:2], "0.10,0,nan,0,0,0,0", *GOOD_ROWS[3:]), 4, "'y'.*non-finite"),
        (csv_text(*GOOD_ROWS[:3], "0.15,0,0,0,0,0,inf"), 5, "'yaw'.*non-finite"),
        (csv_text(*GOOD_ROWS[:1], "0.05,0,0,abc,0,0,0"), 3, "'z'.*not a number"),
        (csv_text(*GOOD_ROWS[:2], "0.10,0,0,0,0,0"), 4, "expected 7 values, got 6"),
        (csv_text(*GOOD_ROWS[:3], "0.10,0,0,0,0,0,0"), 5, "strictly"),
        (csv_text(*GOOD_ROWS[:3], "0.05,0,0,0,0,0,0"), 5, "strictly"),
        (csv_text(*GOOD_ROWS, "0.40,0,0,0,0,0,0"), 7, r"gap of 0\.2 s.*median step 0\.05"),
        (csv_text(*GOOD_ROWS[:1]), None, "at least 2"),
        (csv_text(), None, "at least 2"),
        (csv_text(*GOOD_ROWS, header="t,x,y,z,roll,pitch"), 1, r"missing \['yaw'\]"),
        (
            csv_text(*GOOD_ROWS, header="time,x,y,z,roll,pitch,yaw"),
            1,
            r"missing \['t'\]; unexpected \['time'\]",
        ),
        (csv_text(*GOOD_ROWS, header="t,y,x,z,roll,pitch,yaw"), 1, "wrong order"),
        ("", 1, "missing"),
    ],
    ids=[
        "nan",
        "inf",
        "not-a-number",
        "short-row",
        "repeated-time",
        "time-goes-back",
        "gap",
        "one-sample",
        "no-samples",
        "missing-column",
        "renamed-column",
        "column-order",
        "empty-file",
    ],
)
def test_bad_csv_names_file_and_line(tmp_path, text, line, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ReplayFileError, match=message) as info:
        ReplaySource(path)
    where = f", line {line}" if line is not None else ""
    assert str(info.value).startswith(f"{path}{where}: ")
    assert info.value.path == path
    assert info.value.line == line


def test_csv_lines_count_blank_lines_and_header(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text(csv_text(GOOD_ROWS[0], "", GOOD_ROWS[1], "0.10,0,0,0,nan,0,0"))
    with pytest.raises(ReplayFileError, match=re.escape(f"{path}, line 5: column 'roll'")):
        ReplaySource(path)


@pytest.mark.parametrize("blank", [",,,,,,", " , , , , , , ", ",,"])
def test_a_row_of_blank_fields_is_an_error_not_a_skipped_line(tmp_path, blank):
    path = tmp_path / "blank.csv"
    path.write_text(csv_text(*GOOD_ROWS[:2], blank, *GOOD_ROWS[2:]))
    with pytest.raises(ReplayFileError, match=re.escape(f"{path}, line 4: a row of")):
        ReplaySource(path)


def test_empty_lines_hold_no_sample_and_are_allowed(tmp_path):
    path = tmp_path / "spaced.csv"
    path.write_text(csv_text(GOOD_ROWS[0], "", GOOD_ROWS[1], "   ", *GOOD_ROWS[2:]) + "\n\n")
    assert len(ReplaySource(path).demonstrations()[0]) == len(GOOD_ROWS)


def npz_fields(n: int = 6) -> dict[str, np.ndarray]:
    t = np.arange(n) / 20.0
    return {"t": t, **{k: np.zeros(n) for k in ["x", "y", "z", "roll", "pitch", "yaw"]}}


def _nan_at_3(f):
    f["pitch"][3] = np.nan


def _time_back_at_4(f):
    f["t"][4] = f["t"][2]


def _gap_at_5(f):
    f["t"][5] = 1.0


@pytest.mark.parametrize(
    ("edit", "frame", "message"),
    [
        (_nan_at_3, 3, "'pitch': non-finite value nan"),
        (_time_back_at_4, 4, "strictly"),
        (_gap_at_5, 5, "gap"),
        (lambda f: f.pop("roll"), None, r"missing \['roll'\]"),
        (lambda f: f.update(w=np.zeros(6)), None, r"unexpected \['w'\]"),
        (lambda f: f.update(x=np.zeros(5)), None, "differ in length"),
        (lambda f: f.update(x=np.zeros((6, 1))), None, "'x' must be 1-D"),
        (lambda f: f.update({k: v[:1] for k, v in f.items()}), None, "at least 2"),
    ],
    ids=["nan", "time-goes-back", "gap", "missing", "unexpected", "lengths", "2-d", "one-sample"],
)
def test_bad_npz_names_file_and_frame(tmp_path, edit, frame, message):
    fields = npz_fields()
    edit(fields)
    path = tmp_path / "bad.npz"
    np.savez(path, **fields)
    with pytest.raises(ReplayFileError, match=message) as info:
        ReplaySource(path)
    where = f", frame {frame}" if frame is not None else ""
    assert str(info.value).startswith(f"{path}{where}: ")
    assert info.value.frame == frame


def test_one_bad_file_in_a_folder_fails_the_whole_set(tmp_path):
    t = np.arange(10) / 20.0
    write_csv(tmp_path / "a.csv", t, trajectory(t))
    (tmp_path / "b.csv").write_text(csv_text(*GOOD_ROWS[:2], "0.10,0,0,0,0,nan,0"))
    write_csv(tmp_path / "c.csv", t, trajectory(t))
    with pytest.raises(ReplayFileError, match=re.escape(f"{tmp_path / 'b.csv'}, line 4")):
        ReplaySource(tmp_path)


def test_missing_path_empty_folder_and_other_file_types(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        ReplaySource(tmp_path / "nowhere")
    with pytest.raises(ReplayFileError, match=r"no \*\.csv or \*\.npz"):
        ReplaySource(tmp_path)
    (tmp_path / "demo.json").write_text("{}")
    with pytest.raises(ReplayFileError, match="expected .csv or .npz"):
        ReplaySource(tmp_path / "demo.json")
    np.save(tmp_path / "single.npy", np.zeros(3))
    (tmp_path / "single.npy").rename(tmp_path / "single.npz")
    with pytest.raises(ReplayFileError, match="single array"):
        ReplaySource(tmp_path / "single.npz")
