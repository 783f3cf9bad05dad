"""LSLSource against a real pylsl outlet in this process, pushing a known trajectory."""

from __future__ import annotations

import sys
import threading
import time
import uuid
from collections.abc import Iterator

import numpy as np
import pytest

from fabco_demonstrators.pose_sources import LSLSource, wrap_angle

try:
    import pylsl
except (ImportError, RuntimeError) as err:  # RuntimeError: pylsl found no liblsl binary
    pytest.skip(f"pylsl or its liblsl library cannot be loaded: {err}", allow_module_level=True)

SPEED = 0.1  # m/s along x: x / SPEED recovers the trajectory time of any output pose
YAW_RATE = 4.0  # rad/s: yaw wraps through pi at least once in any 2 s window


def trajectory(tau: np.ndarray) -> np.ndarray:
    """(N, 6) poses at trajectory times ``tau`` (seconds)."""
    return np.column_stack(
        [
            SPEED * tau,
            0.05 * np.sin(2 * tau),
            np.full_like(tau, 0.2),
            0.2 * np.sin(tau),
            np.zeros_like(tau),
            wrap_angle(3.0 + YAW_RATE * tau),
        ]
    )


def make_outlet(channels: int = 6, rate: float = 100.0) -> tuple[str, pylsl.StreamOutlet]:
    name = f"fabco-test-{uuid.uuid4().hex[:8]}"
    info = pylsl.StreamInfo(name, "MoCap", channels, rate, pylsl.cf_double64, name)
    outlet = pylsl.StreamOutlet(info)
    if not pylsl.resolve_byprop("name", name, 1, 5.0):
        pytest.skip(
            "liblsl loads, but a stream outlet created in this process does not resolve "
            "within 5 s (LSL discovery over multicast/loopback is blocked in this sandbox)"
        )
    return name, outlet


@pytest.fixture
def mocap(request: pytest.FixtureRequest) -> Iterator[tuple[str, float]]:
    """A 6-channel outlet streaming ``trajectory`` from a background thread at ``rate`` Hz
    (the test's parameter, default 100), sender-timestamped; every 7th sample is NaN
    (markers occluded). Yields the stream name and rate."""
    rate = getattr(request, "param", 100.0)
    name, outlet = make_outlet(rate=rate)
    stop = threading.Event()

    def push() -> None:
        t0 = pylsl.local_clock()
        for i in range(int(60 * rate)):
            if stop.is_set():
                return
            pose = trajectory(np.array([i / rate]))[0]
            if i % 7 == 3:
                pose[:] = np.nan
            outlet.push_sample(pose.tolist(), t0 + i / rate)
            stop.wait(1.0 / rate)  # pacing only

    thread = threading.Thread(target=push, daemon=True)
    thread.start()
    yield name, rate
    stop.set()
    thread.join()


@pytest.mark.parametrize(
    ("mocap", "fps"),
    [(100.0, 20), (10.0, 40)],  # mocap faster than the dataset rate, and slower
    ids=["100Hz-to-20", "10Hz-to-40"],
    indirect=["mocap"],
)
def test_live_stream_is_resampled_to_the_dataset_rate(mocap, fps):
    name, rate = mocap
    with LSLSource(name, fps=fps, timeout=5.0) as source:
        demo = source.record(duration_s=2.0)
        assert source.n_skipped > 0  # the NaN samples were dropped, not passed on
    assert demo.shape == (2 * fps, 6) and demo.dtype == np.float64
    assert np.all(np.isfinite(demo))
    # one output pose per 1/fps of stream time
    np.testing.assert_allclose(np.diff(demo[:, 0]), SPEED / fps, atol=1e-5)
    # yaw keeps turning at its rate across the +-pi wrap, and stays in (-pi, pi]
    np.testing.assert_allclose(wrap_angle(np.diff(demo[:, 5])), YAW_RATE / fps, atol=1e-3)
    assert np.any(np.abs(np.diff(demo[:, 5])) > np.pi)  # the window did cross the wrap
    assert np.all((demo[:, 3:] > -np.pi) & (demo[:, 3:] <= np.pi))
    # every pose matches the known trajectory at its time, up to the error of linear
    # interpolation across a skipped sample: (2 / rate)^2 / 8 * |second derivative| <= 0.2
    expected = trajectory(demo[:, 0] / SPEED)
    atol = 0.2 * (2.0 / rate) ** 2 / 8 + 1e-5
    np.testing.assert_allclose(demo[:, :3], expected[:, :3], atol=atol)
    np.testing.assert_allclose(wrap_angle(demo[:, 3:] - expected[:, 3:]), 0.0, atol=atol)


def test_poses_yields_one_pose_at_a_time(mocap):
    with LSLSource(mocap[0], fps=10) as source:
        stream = source.poses()
        first, second = next(stream), next(stream)
    assert first.shape == (6,)
    assert second[0] - first[0] == pytest.approx(SPEED / 10, abs=1e-5)


def test_stream_with_wrong_channel_count_is_refused():
    name, _outlet = make_outlet(channels=3)
    with pytest.raises(ValueError, match="has 3 channels; expected 6"):
        LSLSource(name, timeout=5.0)


def test_missing_stream_times_out_with_its_name():
    with pytest.raises(TimeoutError, match="no LSL stream named 'fabco-absent'"):
        LSLSource("fabco-absent", timeout=0.2)


def test_silent_stream_times_out():
    name, _outlet = make_outlet()
    with (
        LSLSource(name, timeout=0.2) as source,
        pytest.raises(TimeoutError, match=f"no sample from LSL stream '{name}'"),
    ):
        source.record(n_frames=1)


def test_record_needs_exactly_one_length(mocap):
    with LSLSource(mocap[0]) as source, pytest.raises(ValueError, match="exactly one"):
        source.record(duration_s=1.0, n_frames=20)


def test_missing_pylsl_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pylsl", None)  # as if pylsl were not installed
    with pytest.raises(ImportError, match=r"pip install 'fabco\[hardware\]'"):
        LSLSource("anything")


def test_a_stream_in_millimetres_is_refused_with_the_unit() -> None:
    name, outlet = make_outlet()
    stop = threading.Event()

    def push() -> None:
        for i in range(3000):
            if stop.is_set():
                return
            pose = trajectory(np.array([i / 100.0]))[0]
            pose[:3] *= 1000.0  # mm
            outlet.push_sample(pose.tolist())
            stop.wait(0.01)

    thread = threading.Thread(target=push, daemon=True)
    thread.start()
    try:
        with (
            LSLSource(name, fps=20, timeout=5.0) as source,
            pytest.raises(ValueError, match=f"'{name}': 20 samples in a row.*in mm\\?"),
        ):
            source.record(n_frames=10)
    finally:
        stop.set()
        thread.join()


def _push_then_stop(outlet: pylsl.StreamOutlet, samples: int) -> threading.Thread:
    """Push ``samples`` of ``trajectory`` at 100 Hz from a thread, after 0.2 s, then stop."""

    def push() -> None:
        time.sleep(0.2)
        t0 = pylsl.local_clock()
        for i in range(samples):
            outlet.push_sample(trajectory(np.array([i / 100.0]))[0].tolist(), t0 + i / 100.0)
            time.sleep(0.01)

    thread = threading.Thread(target=push, daemon=True)
    thread.start()
    return thread


def test_a_stream_that_stops_ends_the_demonstration():
    """The sender's stop (no sample for ``timeout`` after the first) is the end of a
    demonstration: ``poses`` ends after the last pose instead of raising."""
    name, outlet = make_outlet()
    with LSLSource(name, fps=20, timeout=1.0) as source:
        thread = _push_then_stop(outlet, 50)  # 0.49 s of stream time
        demo = np.array(list(source.poses()))
        thread.join()
    assert len(demo) == 10  # grid times 0, 0.05 ... 0.45 s
    np.testing.assert_allclose(demo[:, 0], SPEED * np.arange(10) / 20, atol=1e-6)


def test_a_recording_longer_than_the_stream_names_what_it_got():
    name, outlet = make_outlet()
    with LSLSource(name, fps=20, timeout=1.0) as source:
        thread = _push_then_stop(outlet, 50)
        with pytest.raises(TimeoutError, match=f"'{name}' stopped after 10 of 40 frames"):
            source.record(n_frames=40)
        thread.join()
