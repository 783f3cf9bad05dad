"""Haptic feedback devices: the vibration motors in the demonstration interface's handle.

The online feasibility estimator turns each demonstrated pose into a haptic value
``s_PWM`` in [0, 1] (paper, "Multimodal feasibility feedback": 0 while ``1 - f_t < tau``,
else ``1 - f_t``); a :class:`HapticDevice` turns that value into vibration. Call
:meth:`HapticDevice.send` once per control step (20 Hz by default), also when the value
does not change.

Devices
-------
- :class:`RecordingHaptics` keeps every value sent (``.values``), for simulation and tests.
- :class:`SerialHaptics` also writes each value to a microcontroller over a serial port.
- :func:`open_haptics` builds either from a short spec string (``"none"``,
  ``"serial:/dev/ttyUSB0@115200"``), for command lines.

Serial protocol
---------------
One byte per update, nothing else: no header, no terminator, no reply. The byte is the
8-bit PWM duty ``floor(255 * pwm + 0.5)`` (:func:`pwm_to_byte`: the nearest integer, halves
rounded up, as Arduino code writes it), so 0.0 -> 0 (motors off), 0.5 -> 128 (127.5 rounded
up), 1.0 -> 255 (full duty). Every byte value is a complete
command, so the receiver never has to resynchronise. Default line settings: 115200 baud,
8 data bits, no parity, 1 stop bit. A sketch that drives both motors (through a transistor
or motor driver on PWM pins 5 and 6) with the latest byte, and stops them when the host
falls silent for 0.5 s (10 missed updates at 20 Hz)::

    const int MOTOR_A = 5, MOTOR_B = 6;
    unsigned long lastByteMs = 0;
    void setup() { Serial.begin(115200); pinMode(MOTOR_A, OUTPUT); pinMode(MOTOR_B, OUTPUT); }
    void loop() {
      int duty = -1;
      while (Serial.available() > 0) duty = Serial.read();  // keep only the latest update
      if (duty >= 0) lastByteMs = millis();
      else if (millis() - lastByteMs > 500) duty = 0;       // host gone: stop vibrating
      if (duty >= 0) { analogWrite(MOTOR_A, duty); analogWrite(MOTOR_B, duty); }
    }

Many Arduino boards reset when the port is opened and miss the bytes of their first
second or two; since each byte is the whole state, the next update puts the motors right.
:meth:`SerialHaptics.close` writes a final 0 so the motors stop when the session ends.

A device that disappears mid-session (unplugged cable, dead board: the write raises
``SerialException`` or ``OSError``) issues one :class:`HapticDeviceLostWarning`, writes
nothing more, and keeps recording: the demonstration goes on and ``.values`` still holds
every value the estimator produced.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from types import TracebackType
from typing import Any, Protocol, Self, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from fabco_envs.closing import Closing

_HARDWARE_HINT = "install the hardware extra: pip install 'fabco[hardware]'"


class HapticDeviceLostWarning(RuntimeWarning):
    """A haptic device stopped accepting writes; feedback is off, recording goes on."""


@runtime_checkable
class HapticDevice(Protocol):
    """Anything that renders a haptic value in [0, 1]; usable as a context manager."""

    def send(self, pwm: float) -> None:
        """Render ``pwm`` in [0, 1] (0 = off, 1 = full vibration)."""
        ...

    def close(self) -> None:
        """Stop the device and release it."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


def pwm_to_byte(pwm: float) -> int:
    """The 8-bit PWM duty (0..255) for ``pwm`` in [0, 1]: ``255 * pwm`` rounded to the nearest
    integer, halves up (``floor(255 * pwm + 0.5)``), so a duty of 126.5/255 gives 127.

    The one conversion of FABCO's haptic value to a byte (the serial protocol's byte). Halves
    go up, not to even, because that is what the receiving side's ``(int)(x + 0.5)`` does.
    Raises ValueError, naming the value, if ``pwm`` is NaN, infinite or outside [0, 1].
    """
    duty = 255.0 * _check_pwm(pwm)
    whole = math.floor(duty)
    # duty - whole is exact, unlike duty + 0.5, which can round up just below a half.
    return whole + (duty - whole >= 0.5)


def _check_pwm(pwm: float) -> float:
    if np.ndim(pwm) != 0:
        raise ValueError(f"pwm must be a scalar in [0, 1], got an array of shape {np.shape(pwm)}")
    value = float(pwm)
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"pwm must be a finite number in [0, 1], got {pwm!r}")
    return value


class RecordingHaptics(Closing):
    """A haptic device that only records: every value sent, in order, in ``.values``.

    Stands in for the handle in simulation, and for "no haptic feedback" conditions.
    """

    def __init__(self) -> None:
        self._values: list[float] = []
        self._closed = False

    @property
    def values(self) -> NDArray[np.float64]:
        """Every value passed to :meth:`send`, shape (n,), in [0, 1]."""
        return np.asarray(self._values, dtype=np.float64)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def send(self, pwm: float) -> None:
        """Record ``pwm`` in [0, 1] and render it; ValueError (naming it) when invalid.

        Raises RuntimeError after :meth:`close`.
        """
        value = _check_pwm(pwm)
        if self._closed:
            raise RuntimeError(f"{type(self).__name__}.send() called after close()")
        self._values.append(value)
        self._render(value)

    def _render(self, pwm: float) -> None:
        """Drive the hardware; the recording device has none."""

    def close(self) -> None:
        """Mark the device closed; later :meth:`send` calls raise. Idempotent."""
        self._closed = True


class SerialHaptics(RecordingHaptics):
    """The handle's vibration motors behind a serial port (see the module docstring).

    Args:
        port: a device (``"/dev/ttyUSB0"``, ``"COM3"``) or any pyserial URL
            (``"loop://"``, ``"socket://host:port"``), opened with ``serial.serial_for_url``.
        baudrate: line speed in baud.
        write_timeout: seconds a write may block before the device counts as lost
            (``None`` blocks forever).

    Attributes:
        port: the ``port`` given.
        serial: the open pyserial port object.
    """

    def __init__(
        self, port: str, baudrate: int = 115200, write_timeout: float | None = 0.1
    ) -> None:
        serial = _import_serial()
        super().__init__()
        self.port = port
        self.serial: Any = serial.serial_for_url(
            port, baudrate=baudrate, write_timeout=write_timeout
        )
        self._errors: tuple[type[BaseException], ...] = (serial.SerialException, OSError)
        self._lost = False

    @property
    def lost(self) -> bool:
        """Whether a write failed; from then on values are recorded but not written."""
        return self._lost

    def _render(self, pwm: float) -> None:
        if self._lost:
            return
        try:
            self.serial.write(bytes([pwm_to_byte(pwm)]))
        except self._errors as err:
            self._lost = True
            warnings.warn(
                f"haptic device on {self.port!r} lost ({err}); haptic feedback is off "
                "for the rest of this session, PWM values are still recorded",
                HapticDeviceLostWarning,
                stacklevel=3,
            )

    def close(self) -> None:
        """Write a final 0 (motors off) unless the device is lost, then close the port."""
        if self._closed:
            return
        super().close()
        if not self._lost:
            try:
                self.serial.write(b"\x00")
            except self._errors:
                self._lost = True
        with contextlib.suppress(*self._errors):
            self.serial.close()


def open_haptics(spec: str) -> RecordingHaptics:
    """Build a haptic device from a spec string.

    - ``"none"`` or ``"record"``: :class:`RecordingHaptics` (no hardware);
    - ``"serial:PORT"`` or ``"serial:PORT@BAUD"``: :class:`SerialHaptics`, e.g.
      ``"serial:/dev/ttyUSB0"``, ``"serial:COM3@57600"``, ``"serial:loop://"`` (for tests:
      pyserial's loop port holds 4096 unread bytes, then its writes fail).
    """
    if spec in ("none", "record"):
        return RecordingHaptics()
    kind, sep, port = spec.partition(":")
    if kind != "serial" or not sep or not port:
        raise ValueError(
            f"unknown haptics spec {spec!r}; expected 'none', 'record', 'serial:PORT' "
            "or 'serial:PORT@BAUD'"
        )
    head, at, baud = port.rpartition("@")
    if at and baud.isdigit() and head:
        return SerialHaptics(head, baudrate=int(baud))
    return SerialHaptics(port)


def _import_serial() -> Any:
    try:
        import serial
    except ImportError as err:
        raise ImportError(f"SerialHaptics needs pyserial; {_HARDWARE_HINT}") from err
    return serial
