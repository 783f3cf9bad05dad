"""The simulated robot: its limits, and how a commanded twist becomes joint-rate commands.

The robot carries the peg; its tool-centre point (TCP) is the peg tip. Its pose is
``[x, y, z, roll, pitch, yaw]`` (m, rad) with the Euler angles of scipy's
``Rotation.as_euler("xyz")`` (extrinsic x-y-z: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``).
An action is a target twist ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s; the angular velocity in
the world frame). The robot does not do exactly what it is told:

1. the command is rate limited each control step (:func:`limit_twist`): the norm of the
   linear and of the angular velocity is capped at the speed limits, and the change of each
   per step at ``acceleration limit * dt`` (both with :func:`clip_norm`);
2. a first-order lag with time constant ``lag`` (s) lies between command and motion (MuJoCo
   ``filter`` actuator dynamics);
3. velocity servos with force/torque limits drive six joints (three slides, three hinges), so
   contacts stop the peg instead of being dragged through, and joint ranges keep the TCP in
   the reachable box.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

Box3 = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class Plausible:
    """The largest value of a :class:`RobotLimits` field that a robot of a FABCO task can have,
    its unit, and why."""

    bound: float
    unit: str
    reason: str


PLAUSIBLE_LIMITS: dict[str, Plausible] = {
    "max_linear_speed": Plausible(
        5.0,
        "m/s",
        "the pose checks' step limit: far above any tabletop arm (Franka: 1.7 m/s), far "
        "below a value in mm/s",
    ),
    "max_angular_speed": Plausible(
        30.0, "rad/s", "far above any wrist (Franka: 2.6 rad/s), below a value in deg/s"
    ),
    "max_linear_accel": Plausible(
        100.0, "m/s^2", "about 10 g, far above any arm (Franka: 13 m/s^2)"
    ),
    "max_angular_accel": Plausible(1000.0, "rad/s^2", "far above any wrist (Franka: 25 rad/s^2)"),
    "lag": Plausible(
        1.0, "s", "a robot a second behind its command cannot track a 20 Hz task; catches ms"
    ),
    "reach_margin": Plausible(
        1.0, "m", "more than the whole task workspace; catches a margin in mm"
    ),
    "max_force": Plausible(
        1000.0, "N", "far above what a peg insertion or tracing robot presses (Franka: ~100 N)"
    ),
    "max_torque": Plausible(100.0, "N m", "far above any wrist servo (Franka: 12 N m)"),
}
"""Upper bounds on :class:`RobotLimits` fields for robot limits that come from files
(dataset sidecars, model configs): a value beyond them is a unit mistake or a corrupted file,
not a robot. ``RobotLimits`` itself accepts any positive value, for experiments in simulation;
:meth:`RobotLimits.implausible` applies these."""
MAX_REACH_M = 5.0
"""Largest coordinate of a ``reachable_box`` (m): the pose checks' 5 m from the origin."""


@dataclass(frozen=True)
class RobotLimits:
    """Speed, acceleration and workspace limits of the robot (SI units).

    Attributes:
        max_linear_speed: cap on ``|v|`` (m/s).
        max_angular_speed: cap on ``|w|`` (rad/s).
        max_linear_accel: cap on ``|dv/dt|`` (m/s^2).
        max_angular_accel: cap on ``|dw/dt|`` (rad/s^2).
        lag: time constant of the first-order lag from command to motion (s).
        reach_margin: the reachable box is the task workspace grown by this much on every
            side (m); used when ``reachable_box`` is None.
        reachable_box: explicit ``((xmin, ymin, zmin), (xmax, ymax, zmax))`` of TCP positions
            the robot can reach (m), overriding ``reach_margin``.
        max_force: force limit of the linear joint servos (N).
        max_torque: torque limit of the angular joint servos (N m).
    """

    max_linear_speed: float = 0.25
    max_angular_speed: float = 1.0
    max_linear_accel: float = 1.0
    max_angular_accel: float = 4.0
    lag: float = 0.05
    reach_margin: float = 0.02
    reachable_box: Box3 | None = None
    max_force: float = 20.0
    max_torque: float = 2.0

    def __post_init__(self) -> None:
        for name in (
            "max_linear_speed",
            "max_angular_speed",
            "max_linear_accel",
            "max_angular_accel",
            "lag",
            "max_force",
            "max_torque",
        ):
            value = getattr(self, name)
            if not _is_number(value) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"RobotLimits.{name} must be a positive number, got {value!r}")
        if (
            not _is_number(self.reach_margin)
            or not np.isfinite(self.reach_margin)
            or self.reach_margin < 0
        ):
            raise ValueError(f"RobotLimits.reach_margin must be >= 0, got {self.reach_margin!r}")
        if self.reachable_box is not None:
            try:
                low, high = (np.asarray(b, dtype=float) for b in self.reachable_box)
            except (TypeError, ValueError):
                low = high = np.empty(0)
            if low.shape != (3,) or high.shape != (3,) or not np.all(low < high):
                raise ValueError(
                    "RobotLimits.reachable_box must be ((xmin, ymin, zmin), (xmax, ymax, zmax))"
                    f" with min < max, got {self.reachable_box!r}"
                )
            object.__setattr__(
                self, "reachable_box", (tuple(map(float, low)), tuple(map(float, high)))
            )

    def implausible(self) -> list[str]:
        """One line per field beyond what a robot of a FABCO task can do (``PLAUSIBLE_LIMITS``,
        ``MAX_REACH_M``), naming the field, its value, the bound and the unit."""
        problems = [
            f"robot_limits.{name} = {getattr(self, name)!r} {p.unit} is more than any robot of "
            f"the task can do (at most {p.bound:g} {p.unit}: {p.reason})"
            for name, p in PLAUSIBLE_LIMITS.items()
            if getattr(self, name) > p.bound
        ]
        if self.reachable_box is not None and np.abs(self.reachable_box).max() > MAX_REACH_M:
            problems.append(
                f"robot_limits.reachable_box = {self.reachable_box!r} m reaches beyond "
                f"{MAX_REACH_M:g} m from the origin (in mm?)"
            )
        return problems

    def reach(self, workspace_low: np.ndarray, workspace_high: np.ndarray) -> np.ndarray:
        """The reachable box for a task workspace, as a (2, 3) array ``[low, high]`` (m)."""
        if self.reachable_box is not None:
            return np.array(self.reachable_box, dtype=float)
        margin = self.reach_margin
        return np.array([np.asarray(workspace_low) - margin, np.asarray(workspace_high) + margin])

    def to_dict(self) -> dict:
        """JSON-serialisable form (for model configs and dataset sidecars)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> RobotLimits:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError`` naming them."""
        values = dict(values)
        unknown = sorted(set(values) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(
                f"unknown RobotLimits field(s) {unknown}; known: {[f.name for f in fields(cls)]}"
            )
        if values.get("reachable_box") is not None:
            values["reachable_box"] = tuple(tuple(b) for b in values["reachable_box"])
        return cls(**values)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def robot_limits_from_file(value: object) -> RobotLimits:
    """``RobotLimits`` from the ``robot_limits`` of a sidecar or model config (``None``: the
    defaults). Raises ``ValueError`` naming the field for anything but an object of its fields,
    an invalid field or a value beyond :meth:`RobotLimits.implausible`'s bounds."""
    if value is not None and not isinstance(value, dict):
        raise ValueError(f"robot_limits must be an object of RobotLimits fields, got {value!r}")
    try:
        limits = RobotLimits.from_dict(value or {})
    except TypeError as err:
        raise ValueError(f"robot_limits: {err}") from err
    if problems := limits.implausible():
        raise ValueError(problems[0])
    return limits


def as_robot_limits(value: RobotLimits | dict | None) -> RobotLimits:
    """``value`` as ``RobotLimits``: itself, the defaults for ``None``, or a dict of its fields.

    Raises ``TypeError`` for any other type and ``ValueError`` for unknown or invalid fields.
    """
    if value is None:
        return RobotLimits()
    if isinstance(value, RobotLimits):
        return value
    if isinstance(value, dict):
        return RobotLimits.from_dict(value)
    raise TypeError(
        "robot_limits must be a RobotLimits (or a dict of its fields), "
        f"got {type(value).__name__} {value!r}"
    )


def clip_norm(vectors: np.ndarray, limit: float | np.ndarray) -> np.ndarray:
    """Scale each vector (..., n) down to Euclidean norm ``<= limit``; shorter ones unchanged.

    ``limit`` broadcasts against ``vectors[..., :1]`` (one limit, or one per vector). The squared
    norm is summed with Neumaier's compensation (as Python's ``sum`` of floats does): accurate
    to about half an ulp, so the scaled vectors land on the limit as closely as floats allow.
    """
    vectors = np.asarray(vectors, dtype=np.float64)
    squares = np.square(vectors)
    # Fast path: the plain sum is within n ulps of the exact one, so vectors this far inside
    # the limit are left unchanged by the exact computation below too (the common case).
    if np.all(np.sqrt(squares.sum(axis=-1, keepdims=True)) * (1.0 + 1e-12) <= limit):
        return vectors.copy()
    total, compensation = squares[..., :1], 0.0
    for i in range(1, vectors.shape[-1]):
        x = squares[..., i : i + 1]
        t = total + x
        # the rounding error of total + x, exact for these non-negative terms
        compensation = compensation + ((np.maximum(total, x) - t) + np.minimum(total, x))
        total = t
    norms = np.sqrt(total + compensation)
    return vectors * np.minimum(1.0, limit / np.maximum(norms, 1e-12))


def limit_twist(
    command: np.ndarray, previous: np.ndarray, limits: RobotLimits, dt: float
) -> np.ndarray:
    """Rate-limit a commanded twist: speed caps on the norms, then acceleration caps.

    Args:
        command: the requested twist (6,), m/s and rad/s.
        previous: the twist the limiter passed on the previous step (6,).
        limits: the robot's limits.
        dt: control period (s).

    Returns:
        The twist passed to the robot (6,). Its linear and angular norms never exceed the speed
        limits (the result lies between ``previous`` and the capped command), and it differs
        from ``previous`` by at most ``accel * dt`` in each part.
    """
    speed = (limits.max_linear_speed, limits.max_angular_speed)
    accel = (limits.max_linear_accel * dt, limits.max_angular_accel * dt)
    prev = np.asarray(previous, dtype=np.float64).tolist()
    target = _clip_twist_parts(np.asarray(command, dtype=np.float64).tolist(), speed)
    change = _clip_twist_parts([t - p for t, p in zip(target, prev, strict=True)], accel)
    return np.array([p + c for p, c in zip(prev, change, strict=True)])


def _clip_twist_parts(twist: list[float], limits: tuple[float, float]) -> list[float]:
    """:func:`clip_norm` of a twist's linear and angular parts (6 floats) to ``limits``.

    The control loop calls this twice per step, mostly with both parts inside their limits:
    that case is checked on Python floats, with the same operations and order as
    :func:`clip_norm`'s fast path (so the same result, the twist unchanged); else clip_norm."""
    for part, limit in ((twist[:3], limits[0]), (twist[3:], limits[1])):
        if (
            not math.sqrt(part[0] * part[0] + part[1] * part[1] + part[2] * part[2]) * (1.0 + 1e-12)
            <= limit
        ):
            bounds = np.array(limits)[:, None]
            return clip_norm(np.array(twist).reshape(2, 3), bounds).reshape(6).tolist()
    return twist


def euler_rate_matrix(euler: np.ndarray) -> np.ndarray:
    """Matrix ``E`` with ``w = E @ [roll_rate, pitch_rate, yaw_rate]`` for extrinsic xyz Euler.

    ``R = Rz(yaw) Ry(pitch) Rx(roll)`` gives ``w = Rz Ry e_x roll' + Rz e_y pitch' + e_z yaw'``
    (world-frame angular velocity). ``E`` is singular at ``pitch = +-pi/2``; the pitch joint's
    range keeps the robot away from there.
    """
    _, pitch, yaw = euler
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, -sy, 0.0],
            [sy * cp, cy, 0.0],
            [-sp, 0.0, 1.0],
        ]
    )


def angular_velocity_to_euler_rates(euler: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Euler-angle rates (roll', pitch', yaw') in rad/s for a world angular velocity ``omega``.

    ``euler`` and ``omega`` are (..., 3) (rad, rad/s); the result has their broadcast shape.
    The closed-form inverse of :func:`euler_rate_matrix`:
    ``roll' = (cy wx + sy wy) / cp``, ``pitch' = cy wy - sy wx``, ``yaw' = wz + sp roll'``.
    It also maps a small rotation vector ``w dt`` to the Euler-angle change it causes.
    """
    euler, omega = np.asarray(euler, dtype=np.float64), np.asarray(omega, dtype=np.float64)
    c, s = np.cos(euler[..., 1:]), np.sin(euler[..., 1:])  # pitch and yaw together
    if euler.shape == omega.shape == (3,):
        # One pose (the env's per-step case): the same operations on Python floats.
        (cp, cy), (sp, sy) = c.tolist(), s.tolist()
        wx, wy, wz = omega.tolist()
        roll = (cy * wx + sy * wy) / cp
        return np.array([roll, cy * wy - sy * wx, wz + sp * roll])
    cp, cy, sp, sy = c[..., 0], c[..., 1], s[..., 0], s[..., 1]
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    roll_rate = (cy * wx + sy * wy) / cp
    return np.stack([roll_rate, cy * wy - sy * wx, wz + sp * roll_rate], axis=-1)


def euler_rates_to_angular_velocity(euler: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """World angular velocity (rad/s) for Euler-angle rates ``rates`` (roll', pitch', yaw')."""
    return euler_rate_matrix(euler) @ rates


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (rad, any shape) to (-pi, pi], exactly: ``angle - k 2pi`` for the one
    integer ``k`` that lands there, so angles already in range come back unchanged.

    A Python float (the env's per-step case) takes a scalar path and gives a float; arrays
    give arrays. Both compute the same exact result.
    """
    if isinstance(angle, float) and math.isfinite(angle):
        wrapped = math.remainder(angle, 2.0 * math.pi)
        return math.pi if wrapped == -math.pi else wrapped
    x = np.asarray(angle, dtype=np.float64)
    if x.size and np.abs(x).max() < np.pi:
        return x.copy()  # already in range (the common case): no work
    # fmod is exact; the shifts by 2 pi below are exact too (Sterbenz lemma).
    x = np.fmod(x, 2.0 * np.pi)
    x = np.where(x > np.pi, x - 2.0 * np.pi, x)
    return np.where(x <= -np.pi, x + 2.0 * np.pi, x)
