"""Haptic devices: recording, the one-byte serial protocol over pyserial, a device lost mid-run."""

from __future__ import annotations

import sys
import types
import warnings

import numpy as np
import pytest
import serial
from serial.urlhandler import protocol_loop

from fabco_demonstrators.haptics import (
    HapticDevice,
    HapticDeviceLostWarning,
    RecordingHaptics,
    SerialHaptics,
    open_haptics,
    pwm_to_byte,
)


def test_recording_keeps_every_value_in_order():
    with RecordingHaptics() as dev:
        for pwm in [0.0, 0.75, 0.75, 1.0, 0.0]:
            dev.send(pwm)
        np.testing.assert_array_equal(dev.values, [0.0, 0.75, 0.75, 1.0, 0.0])
        assert dev.values.dtype == np.float64
    assert dev.closed
    assert isinstance(dev, HapticDevice)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -0.01, 1.01])
def test_invalid_pwm_is_rejected_and_named(bad):
    dev = RecordingHaptics()
    with pytest.raises(ValueError, match=repr(bad)):
        dev.send(bad)
    assert dev.values.size == 0


def test_send_after_close_raises():
    dev = RecordingHaptics()
    dev.close()
    with pytest.raises(RuntimeError, match="after close"):
        dev.send(0.5)


def test_pwm_byte_is_nearest_8bit_duty():
    assert [pwm_to_byte(v) for v in [0.0, 0.2, 0.5, 0.7, 1.0]] == [0, 51, 128, 179, 255]


def test_pwm_byte_rounds_every_half_up():
    # k + 0.5 over 255 lies between two bytes: an Arduino's (int)(x + 0.5) gives k + 1
    assert [pwm_to_byte((k + 0.5) / 255) for k in range(255)] == list(range(1, 256))
    assert pwm_to_byte(126.5 / 255) == 127
    for k in range(255):  # the largest duty whose 255 * pwm lies below the half goes down
        pwm = (k + 0.5) / 255
        while 255.0 * pwm >= k + 0.5:
            pwm = float(np.nextafter(pwm, 0.0))
        assert pwm_to_byte(pwm) == k


def test_serial_writes_one_byte_per_update():
    pwms = [0.0, 0.2, 0.5, 0.7, 1.0, 0.0]
    dev = SerialHaptics("loop://")
    for pwm in pwms:
        dev.send(pwm)
    # loop:// hands back everything written to the port, byte for byte
    assert list(dev.serial.read(len(pwms))) == [0, 51, 128, 179, 255, 0]
    assert dev.serial.in_waiting == 0
    np.testing.assert_array_equal(dev.values, pwms)
    assert not dev.lost
    dev.close()
    assert not dev.serial.is_open


def test_missing_pyserial_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "serial", None)  # as if pyserial were not installed
    with pytest.raises(ImportError, match=r"pip install 'fabco\[hardware\]'"):
        SerialHaptics("loop://")


def test_open_haptics_specs():
    assert type(open_haptics("none")) is RecordingHaptics
    assert type(open_haptics("record")) is RecordingHaptics
    with open_haptics("serial:loop://") as dev:
        assert isinstance(dev, SerialHaptics)
        assert dev.serial.baudrate == 115200
    with open_haptics("serial:loop://@57600") as dev:
        assert dev.serial.baudrate == 57600
    with pytest.raises(ValueError, match="haptics spec 'vibrate'"):
        open_haptics("vibrate")


def test_device_closed_under_it_warns_once_and_keeps_recording():
    dev = SerialHaptics("loop://")
    dev.send(0.3)
    dev.serial.close()  # the port goes away behind the device's back
    with pytest.warns(HapticDeviceLostWarning) as record:
        for pwm in [0.8, 0.9, 1.0, 0.0]:
            dev.send(pwm)
    assert len(record) == 1
    assert dev.lost
    np.testing.assert_array_equal(dev.values, [0.3, 0.8, 0.9, 1.0, 0.0])
    dev.close()  # no exception either


class _TestPort(protocol_loop.Serial):
    """A loop port that logs every byte written, and whose writes fail after ``writes_left``
    writes, as a real USB adapter's do once it is unplugged."""

    log: list[int] = []
    writes_left: int | None = None  # None: never fails
    error: type[Exception] = serial.SerialException

    def write(self, data):
        if _TestPort.writes_left is not None:
            if _TestPort.writes_left <= 0:
                raise _TestPort.error("write failed: [Errno 5] Input/output error")
            _TestPort.writes_left -= 1
        _TestPort.log.extend(data)
        return super().write(data)


@pytest.fixture
def port_url(monkeypatch):
    """Register the URL ``testport://`` with pyserial's own handler mechanism."""
    package = types.ModuleType("fabco_test_serial_handlers")
    package.__path__ = []
    handler = types.ModuleType("fabco_test_serial_handlers.protocol_testport")
    handler.serial_class_for_url = lambda url: ("loop://", _TestPort)
    monkeypatch.setitem(sys.modules, package.__name__, package)
    monkeypatch.setitem(sys.modules, handler.__name__, handler)
    monkeypatch.setattr(
        serial, "protocol_handler_packages", [*serial.protocol_handler_packages, package.__name__]
    )
    monkeypatch.setattr(_TestPort, "log", [])
    return "testport://"


def test_close_turns_the_motors_off(port_url):
    with SerialHaptics(port_url) as dev:
        dev.send(0.9)
    assert _TestPort.log == [230, 0]
    assert not dev.serial.is_open
    np.testing.assert_array_equal(dev.values, [0.9])  # the closing 0 is not a sent value


@pytest.mark.parametrize("error", [serial.SerialException, OSError])
def test_device_unplugged_mid_session(port_url, monkeypatch, error):
    monkeypatch.setattr(_TestPort, "writes_left", 2)
    monkeypatch.setattr(_TestPort, "error", error)
    pwms = np.linspace(0.0, 1.0, 7)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with open_haptics("serial:" + port_url) as dev:
            for pwm in pwms:
                dev.send(pwm)
    lost = [w for w in caught if issubclass(w.category, HapticDeviceLostWarning)]
    assert len(lost) == 1
    assert "testport://" in str(lost[0].message)
    assert lost[0].filename == __file__  # points at the caller's send()
    assert dev.lost
    np.testing.assert_array_equal(dev.values, pwms)  # every value kept for the dataset
    assert _TestPort.log == [pwm_to_byte(pwms[0]), pwm_to_byte(pwms[1])]  # nothing after loss
