"""Where demonstrated poses come from: replay files and a live Lab Streaming Layer stream.

A pose is the interface's tool-centre point in the world frame, ``[x, y, z, roll, pitch,
yaw]`` in metres and radians (Euler angles as scipy ``Rotation.as_euler("xyz")``), sampled at
the dataset rate ``fps`` (20 Hz by default). Angles come out wrapped to (-pi, pi].

- :class:`ReplaySource` reads recorded demonstrations from CSV/NPZ files, validates them and
  resamples them to ``fps``; it is a :class:`PoseSource` (iterating yields demonstrations).
- :class:`LSLSource` receives a live motion-capture stream through pylsl (the usual bridge
  from OptiTrack, Vicon or Qualisys) and yields one resampled pose per ``1 / fps``.

Resampling, offline and online, is linear interpolation in time: positions directly, each
angle after unwrapping (successive differences taken in (-pi, pi]), then wrapped back to
(-pi, pi]. Interpolating Euler angles one by one is accurate while the source samples are
dense (motion capture runs at 100-360 Hz) and pitch stays away from +-pi/2 (gimbal lock).

Every source states its ``pose_noise``: the std (m) of the white noise on the positions it
delivers (the capture system's, plus the hand's tremor: the jitter no robot should follow).
The feasibility estimator is calibrated for it
(:meth:`fabco_dynamics.models.DynamicsModels.at_pose_noise`) and a recorded dataset keeps
it in its sidecar. Unless told, a motion-capture source is taken to have
:data:`DEFAULT_CAPTURE_NOISE`.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from fabco_envs.closing import Closing
from fabco_envs.pose_checks import pose_range_problems, pose_unit_problems, sample_rate_problem
from fabco_envs.robot import wrap_angle

POSE_FIELDS: tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw")
"""The six pose components, in order (metres, metres, metres, radians, radians, radians)."""

REPLAY_FIELDS: tuple[str, ...] = ("t", *POSE_FIELDS)
"""Columns of a replay file: time in seconds, then the pose."""

DEFAULT_CAPTURE_NOISE = 0.0003
"""Position noise (std, m) of a motion-capture pose source whose own is not given: optical
systems at sub-millimetre accuracy, with a hand's physiological tremor (0.1-0.5 mm)."""

MAX_GAP_FACTOR = 3.0
"""A replay file's time step may be at most this many times its median step."""

MAX_IMPLAUSIBLE_SAMPLES = 20
"""Consecutive LSL samples in impossible units (mm, degrees) after which the stream is refused."""

_ANGLES = slice(3, 6)
_HARDWARE_HINT = "install the hardware extra: pip install 'fabco[hardware]'"


@runtime_checkable
class PoseSource(Protocol):
    """A source of whole demonstrations: iterating yields (T, 6) float64 arrays at ``fps``;
    ``pose_noise`` is the std (m) of the white noise on their positions."""

    fps: float
    pose_noise: float

    def __iter__(self) -> Iterator[NDArray[np.float64]]: ...


def checked_pose_noise(value: object) -> float:
    """``value`` as a pose noise std (m), or a one-line ``ValueError``: it must be a number
    from 0 up to 0.01 m (beyond, it is not a pose source's jitter but another unit: mm?)."""
    if (
        not isinstance(value, int | float | np.floating)
        or isinstance(value, bool)
        or not 0 <= value <= 0.01
    ):
        raise ValueError(f"pose noise must be a std in m from 0 to 0.01 (mm?), got {value!r}")
    return float(value)


class ReplayFileError(ValueError):
    """A replay file is malformed; the message names the file and the line or frame.

    Attributes:
        path: the offending file.
        line: 1-based CSV line (the header is line 1), or None.
        frame: 0-based NPZ frame (index into the arrays), or None.
    """

    def __init__(
        self, path: Path, message: str, line: int | None = None, frame: int | None = None
    ) -> None:
        where = f", line {line}" if line is not None else ""
        where += f", frame {frame}" if frame is not None else ""
        super().__init__(f"{path}{where}: {message}")
        self.path = path
        self.line = line
        self.frame = frame


def resample_poses(
    t: NDArray[np.float64], poses: NDArray[np.float64], fps: float
) -> NDArray[np.float64]:
    """Resample poses to a regular grid ``t[0] + k / fps`` for every grid time <= ``t[-1]``.

    Args:
        t: (N,) strictly increasing timestamps in seconds, N >= 1.
        poses: (N, 6) poses at ``t``.
        fps: output rate in Hz.

    Returns:
        (T, 6) float64, T = floor((t[-1] - t[0]) * fps) + 1 (with a 1e-9 tolerance),
        positions interpolated linearly, angles unwrapped, interpolated and re-wrapped.
    """
    t = np.asarray(t, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    n_out = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    grid = t[0] + np.arange(n_out) / fps
    source = poses.copy()
    source[:, _ANGLES] = np.unwrap(poses[:, _ANGLES], axis=0)
    out = np.column_stack([np.interp(grid, t, source[:, d]) for d in range(6)])
    out[:, _ANGLES] = wrap_angle(out[:, _ANGLES])
    return out


class ReplaySource:
    """Recorded demonstrations replayed from files, resampled to ``fps``.

    ``path`` is one file (one demonstration) or a folder whose ``*.csv`` and ``*.npz`` files,
    sorted by name, are one demonstration each. A CSV file has the header exactly
    ``t,x,y,z,roll,pitch,yaw`` and one sample per line; an NPZ file holds exactly those seven
    1-D arrays of equal length. Units: seconds, metres, radians.

    Every file is read and checked when the source is built, so nothing is returned from a
    set with a bad file. :class:`ReplayFileError` names the file and the CSV line (1-based,
    the header is line 1) or NPZ frame (0-based) for: missing or unexpected columns,
    unparsable, NaN or infinite values, timestamps that are not strictly increasing, a gap
    (a time step more than :data:`MAX_GAP_FACTOR` = 3 times the file's median step; the
    line or frame named is the sample after the gap), fewer than 2 samples, a binary file
    given as CSV, and values in the wrong units (:mod:`fabco_envs.pose_checks`: timestamps
    that imply a rate below 1 Hz — ms? —, positions beyond 5 m — mm? —, angles beyond ±2π —
    degrees? —, steps faster than 5 m/s or 30 rad/s).

    Attributes:
        fps: output rate in Hz.
        paths: the file of each demonstration, in order.
        pose_noise: std (m) of the white noise on the recorded positions (the capture
            system's and the hand's tremor).
    """

    def __init__(
        self, path: str | Path, fps: float = 20.0, pose_noise: float = DEFAULT_CAPTURE_NOISE
    ) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.fps = float(fps)
        self.pose_noise = checked_pose_noise(pose_noise)
        self.paths = _replay_files(Path(path))
        self._demos = [resample_poses(*read_replay_file(p), self.fps) for p in self.paths]

    def demonstrations(self) -> list[NDArray[np.float64]]:
        """Each demonstration as a (T_i, 6) float64 array at ``fps`` (copies)."""
        return [demo.copy() for demo in self._demos]

    def __iter__(self) -> Iterator[NDArray[np.float64]]:
        return iter(self.demonstrations())

    def __len__(self) -> int:
        return len(self._demos)


def read_replay_file(path: str | Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Read and validate one replay file (CSV or NPZ, see :class:`ReplaySource`).

    Returns:
        ``(t, poses)``: (N,) seconds and (N, 6) poses as stored, N >= 2.
    """
    path = Path(path)
    lines: list[int] | None = None  # CSV line of each sample; NPZ errors name frames
    if path.suffix == ".csv":
        t, poses, lines = _read_csv(path)
    elif path.suffix == ".npz":
        t, poses = _read_npz(path)
    else:
        raise ReplayFileError(path, "unsupported file type; expected .csv or .npz")

    def sample_error(i: int, message: str) -> ReplayFileError:
        if lines is None:
            return ReplayFileError(path, message, frame=i)
        return ReplayFileError(path, message, line=lines[i])

    if len(t) < 2:
        raise ReplayFileError(path, f"{len(t)} sample(s); a demonstration needs at least 2")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise sample_error(
            i, f"timestamps must increase strictly: t = {float(t[i])} s after {float(t[i - 1])} s"
        )
    median = float(np.median(steps))
    gaps = np.flatnonzero(steps > MAX_GAP_FACTOR * median)
    if gaps.size:
        i = int(gaps[0]) + 1
        raise sample_error(
            i,
            f"gap of {steps[i - 1]:.6g} s before this sample (more than {MAX_GAP_FACTOR:g} x "
            f"the median step {median:.6g} s)",
        )
    if problem := sample_rate_problem(t):
        raise ReplayFileError(path, f"column 't': {problem}")
    if problems := pose_unit_problems(poses, fps=1.0 / median):
        raise ReplayFileError(path, "; ".join(problems))
    return t, poses


def _replay_files(path: Path) -> list[Path]:
    if not path.exists():
        raise FileNotFoundError(f"replay path does not exist: {path}")
    if path.is_file():
        return [path]
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix in (".csv", ".npz"))
    if not files:
        raise ReplayFileError(path, "folder holds no *.csv or *.npz replay files")
    return files


def _column_error(path: Path, found: list[str], line: int | None = None) -> ReplayFileError:
    missing = [c for c in REPLAY_FIELDS if c not in found]
    unexpected = [c for c in found if c not in REPLAY_FIELDS]
    parts = [f"missing {missing}"] if missing else []
    parts += [f"unexpected {unexpected}"] if unexpected else []
    detail = "; ".join(parts) if parts else f"columns in the wrong order {found}"
    return ReplayFileError(path, f"columns must be exactly {list(REPLAY_FIELDS)}: {detail}", line)


def _read_csv(path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64], list[int]]:
    rows: list[list[float]] = []
    lines: list[int] = []
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as err:
        raise ReplayFileError(
            path, f"not a text CSV file (byte {err.start} is not UTF-8: binary data?)"
        ) from None
    if "\x00" in text:
        raise ReplayFileError(path, "not a text CSV file (it holds NUL bytes: binary data?)")
    with io.StringIO(text, newline="") as f:
        reader = csv.reader(f)
        header = [name.strip() for name in next(reader, [])]
        if tuple(header) != REPLAY_FIELDS:
            raise _column_error(path, header, line=1)
        for fields in reader:
            # An empty line holds no sample; a row of separators with blank fields is a
            # sample whose values were lost, which must not silently vanish from the path.
            if not fields or (len(fields) == 1 and not fields[0].strip()):
                continue
            line = reader.line_num
            if all(not v.strip() for v in fields):
                raise ReplayFileError(
                    path, f"a row of {len(fields)} blank fields (a sample without values)", line
                )
            if len(fields) != len(REPLAY_FIELDS):
                raise ReplayFileError(
                    path, f"expected {len(REPLAY_FIELDS)} values, got {len(fields)}", line
                )
            row = []
            for name, text in zip(REPLAY_FIELDS, fields, strict=True):
                try:
                    value = float(text)
                except ValueError:
                    raise ReplayFileError(
                        path, f"column {name!r}: not a number: {text!r}", line
                    ) from None
                if not math.isfinite(value):
                    raise ReplayFileError(path, f"column {name!r}: non-finite value {text!r}", line)
                row.append(value)
            rows.append(row)
            lines.append(line)
    data = np.array(rows, dtype=np.float64).reshape(-1, len(REPLAY_FIELDS))
    return data[:, 0], data[:, 1:], lines


def _read_npz(path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise ReplayFileError(path, f"not a readable .npz archive ({err})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ReplayFileError(path, "holds a single array, not an .npz archive of named arrays")
    with archive:
        if set(archive.files) != set(REPLAY_FIELDS):
            raise _column_error(path, sorted(archive.files))
        columns = []
        for name in REPLAY_FIELDS:
            try:
                column = archive[name]
            except ValueError as err:
                raise ReplayFileError(path, f"array {name!r} cannot be read ({err})") from None
            if column.ndim != 1 or not np.issubdtype(column.dtype, np.number):
                raise ReplayFileError(
                    path,
                    f"array {name!r} must be 1-D numeric, got shape {column.shape} "
                    f"dtype {column.dtype}",
                )
            columns.append(column.astype(np.float64))
    lengths = {name: len(c) for name, c in zip(REPLAY_FIELDS, columns, strict=True)}
    if len(set(lengths.values())) > 1:
        raise ReplayFileError(path, f"arrays differ in length: {lengths}")
    data = np.column_stack(columns)
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        frame, col = (int(v) for v in bad[0])
        raise ReplayFileError(
            path,
            f"array {REPLAY_FIELDS[col]!r}: non-finite value {float(data[frame, col])}",
            frame=frame,
        )
    return data[:, 0], data[:, 1:]


class LSLSource(Closing):
    """A live pose stream over Lab Streaming Layer, resampled to ``fps`` as samples arrive.

    The outlet (the motion-capture bridge) should publish a stream of type ``"MoCap"`` with
    6 numeric channels ``x, y, z, roll, pitch, yaw`` in metres and radians (Euler "xyz"),
    timestamped by the sender. The stream is resolved by name when the source is built.

    Online resampling: sample timestamps are mapped to this machine's LSL clock; the output
    grid starts at the first sample received by :meth:`poses` and steps by ``1 / fps``. The
    pose for grid time ``g`` is interpolated (positions linearly, angles unwrapped) between
    the two samples around ``g``, and is yielded as soon as the first sample at or after
    ``g`` arrives: latency is one source sample period at most (e.g. 4 ms at 240 Hz).
    Samples with NaN/inf values (markers occluded) or a timestamp not after the previous one
    are skipped and counted in ``n_skipped``; the grid interpolates across them. So are
    samples no pose in m and rad can be (a position beyond 5 m, an angle beyond ±2π: a marker
    glitch), but :data:`MAX_IMPLAUSIBLE_SAMPLES` of them in a row mean the stream is in other
    units (mm, degrees), and ``ValueError`` says which. Every grid
    pose is yielded, in order, so a consumer slower than ``fps`` falls behind real time
    (samples wait in the inlet's buffer).

    Args:
        stream_name: the LSL stream's name.
        fps: output rate in Hz.
        timeout: seconds to wait for the stream to resolve and, later, for each sample.
        pose_noise: std (m) of the white noise on the streamed positions (the capture
            system's and the hand's tremor).

    Raises:
        ImportError: pylsl (or its liblsl library) is missing.
        TimeoutError: no stream of that name was found within ``timeout``.
        ValueError: the stream does not have exactly 6 numeric channels.
    """

    def __init__(
        self,
        stream_name: str,
        fps: float = 20.0,
        timeout: float = 5.0,
        pose_noise: float = DEFAULT_CAPTURE_NOISE,
    ) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.pose_noise = checked_pose_noise(pose_noise)
        pylsl = _import_pylsl()
        self.stream_name = stream_name
        self.fps = float(fps)
        self.timeout = float(timeout)
        self.n_skipped = 0
        found = pylsl.resolve_byprop("name", stream_name, 1, self.timeout)
        if not found:
            raise TimeoutError(
                f"no LSL stream named {stream_name!r} found within {self.timeout:g} s; "
                "is the motion-capture bridge running and on this network?"
            )
        info = found[0]
        if info.channel_count() != len(POSE_FIELDS):
            raise ValueError(
                f"LSL stream {stream_name!r} has {info.channel_count()} channels; expected 6 "
                f"({', '.join(POSE_FIELDS)})"
            )
        if info.channel_format() == pylsl.cf_string:
            raise ValueError(f"LSL stream {stream_name!r} carries strings; expected numbers")
        self._inlet: Any = pylsl.StreamInlet(info, processing_flags=pylsl.proc_clocksync)
        self._inlet.open_stream(timeout=self.timeout)

    def poses(self) -> Iterator[NDArray[np.float64]]:
        """Yield one (6,) float64 pose per ``1 / fps`` of stream time until the stream stops.

        Samples buffered before the call are discarded. The stream has stopped (the
        demonstration is over, the iterator ends) when no sample arrives for ``timeout``
        seconds after the first one; raises TimeoutError when none arrives at all.
        """
        self._inlet.flush()
        period = 1.0 / self.fps
        t0 = t_prev = -math.inf
        p_prev = np.zeros(6)
        k = implausible = 0
        while True:
            sample, stamp = self._inlet.pull_sample(timeout=self.timeout)
            if sample is None and k > 0:
                return
            if sample is None:
                raise TimeoutError(
                    f"no sample from LSL stream {self.stream_name!r} for {self.timeout:g} s"
                )
            pose = np.asarray(sample, dtype=np.float64)
            if not (np.all(np.isfinite(pose)) and stamp > t_prev):
                self.n_skipped += 1
                continue
            if problems := pose_range_problems(pose):
                self.n_skipped += 1
                implausible += 1
                if implausible >= MAX_IMPLAUSIBLE_SAMPLES:
                    raise ValueError(
                        f"LSL stream {self.stream_name!r}: {implausible} samples in a row in the "
                        f"wrong units, e.g. {'; '.join(problems)}"
                    )
                continue
            implausible = 0
            if k == 0:  # the grid starts at the first valid sample
                t0 = stamp
                k = 1
                yield np.concatenate([pose[:3], wrap_angle(pose[_ANGLES])])
            else:
                pose[_ANGLES] = p_prev[_ANGLES] + wrap_angle(pose[_ANGLES] - p_prev[_ANGLES])
                while (g := t0 + k * period) <= stamp:
                    out = p_prev + (g - t_prev) / (stamp - t_prev) * (pose - p_prev)
                    out[_ANGLES] = wrap_angle(out[_ANGLES])
                    yield out
                    k += 1
            t_prev, p_prev = stamp, pose

    def record(
        self, duration_s: float | None = None, n_frames: int | None = None
    ) -> NDArray[np.float64]:
        """Record a demonstration from now: ``n_frames`` poses, or ``round(duration_s * fps)``.

        Returns:
            (n_frames, 6) float64 poses at ``fps``.
        """
        if (duration_s is None) == (n_frames is None):
            raise ValueError("give exactly one of duration_s and n_frames")
        n = round(duration_s * self.fps) if duration_s is not None else n_frames
        if n < 1:
            raise ValueError(f"a recording needs at least 1 frame, got {n}")
        poses = list(itertools.islice(self.poses(), n))
        if len(poses) < n:
            raise TimeoutError(
                f"LSL stream {self.stream_name!r} stopped after {len(poses)} of {n} frames"
            )
        return np.stack(poses)

    def close(self) -> None:
        """Close the inlet."""
        self._inlet.close_stream()


def _import_pylsl() -> Any:
    try:
        import pylsl
    except ImportError as err:
        raise ImportError(f"LSLSource needs pylsl; {_HARDWARE_HINT}") from err
    except RuntimeError as err:  # pylsl raises this when its liblsl binary is missing
        raise ImportError(f"pylsl cannot load liblsl ({err}); {_HARDWARE_HINT}") from err
    return pylsl
