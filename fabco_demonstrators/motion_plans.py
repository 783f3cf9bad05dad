"""How a simulated subject moves: smooth noise, minimum-jerk segments and the motion plans
of the two tasks."""

from __future__ import annotations

import math

import numpy as np

from fabco_demonstrators.subjects import CIRCLE, PEG, SubjectParams
from fabco_envs.circle_tracing import CIRCLE_CENTER, CIRCLE_RADIUS, LAPS_REQUIRED, CircleTracingEnv
from fabco_envs.peg_insertion import (
    LEFT_VIAL,
    OBSTACLE_HEIGHT,
    RIGHT_VIAL,
    VIAL_HEIGHT,
    PegInsertionEnv,
)
from fabco_envs.tracking import minimum_jerk

WOBBLE_TIME = 1.0
"""Time constant (s) of the orientation wobble."""


MIN_SEGMENT = 0.3
"""Shortest duration (s) of a minimum-jerk segment."""


# Per-demonstration draws that are not subject parameters (uniform unless noted).
START_DWELL = (0.1, 0.3)
"""Rest before moving (s)."""


VIA_PAUSE = (0.05, 0.2)
"""Pause above each vial (s), peg."""


LIFT_SPEED_FRACTION = 0.5
"""Peak speed of the lift out of the vial, as a fraction of the transport speed."""


LIFT_HEIGHT_SD = 0.005
"""Demo-to-demo sd (m) of the via-point height above the vials, kept in [0.075, 0.13] m."""


MIN_APEX = OBSTACLE_HEIGHT + 0.02
"""Nobody passes the wall with the tip less than 20 mm above it (m)."""


ALIGN_HEIGHT = VIAL_HEIGHT + 0.006
"""Tip height (m) at which the peg is aligned over the goal bore before going in."""


ALIGN_ERROR = 0.001
"""Bound (m) of the alignment error per axis (normal, sd 0.7 mm, clipped)."""


FINAL_HEIGHT = (0.015, 0.025)
"""Final tip height in the goal vial (m)."""


RAMP_TIME = (0.4, 0.6)
"""Speed-up at the start and slow-down at the end of the tracing (s), circle."""


LIFT_OFF_HEIGHT = (0.03, 0.05)
"""Tip height after the tracing (m), circle."""


OVERSHOOT = (0.1, 0.4)
"""Angle (rad) past five laps at which the slow-down and lift-off begin, circle."""


TREMOR_FREQUENCY_SD = 0.3
"""Demo-to-demo sd (Hz) of the tremor frequency."""


APPROACH_SPEED = 0.08
"""Peak speed (m/s) of the calm move from a requested start pose to the usual motion."""


def _min_jerk_integral(u: float) -> float:
    """Integral of :func:`~fabco_envs.tracking.minimum_jerk` from 0 to u (u in [0, 1]):
    u^4 (2.5 - 3u + u^2)."""
    return u**4 * (2.5 + u * (-3.0 + u))


def _segment_time(distance: float, peak_speed: float) -> float:
    """Duration (s) of a straight minimum-jerk segment with the given peak speed."""
    return max(MIN_SEGMENT, 1.875 * distance / peak_speed)


class _SmoothNoise:
    """Smooth random drift: white noise through two first-order low-passes in series.

    ``y <- a y + e``, ``x <- a x + (1 - a) y`` with ``a = exp(-dt / time)``; ``e`` is scaled
    so that ``x`` has the stationary sd ``std``. Unlike a plain Ornstein-Uhlenbeck process
    ``x`` has a finite velocity, as a drifting hand has. Starts in the stationary state.
    """

    def __init__(
        self, std: float, time: float, dt: float, size: int, rng: np.random.Generator
    ) -> None:
        a = math.exp(-dt / time)
        self._a = a
        # Stationary variances: Var(y) = e^2 / (1 - a^2), Var(x) = e^2 (1 + a^2) / ((1 - a^2)
        # (1 + a)^2), Cov(x, y) = Var(y) / (1 + a).
        self._e = std * (1 + a) * math.sqrt((1 - a * a) / (1 + a * a))
        y_std = self._e / math.sqrt(1 - a * a)
        self.y = y_std * rng.standard_normal(size)
        self.value = self.y / (1 + a) + a * y_std / (1 + a) * rng.standard_normal(size)

    def step(self, rng: np.random.Generator) -> np.ndarray:
        """Advance one step; return the new value."""
        a = self._a
        self.y = a * self.y + self._e * rng.standard_normal(len(self.y))
        self.value = a * self.value + (1 - a) * self.y
        return self.value


class _PegPlan:
    """One planned peg demonstration: segments in phase time (s) and their via points."""

    on_table = False

    def __init__(self, p: SubjectParams, speed: float, rng: np.random.Generator) -> None:
        self.clearance = max(MIN_APEX, p.clearance + p.clearance_variability * rng.normal())
        self.lateral = p.lateral_offset + p.lateral_variability * rng.normal()
        self.via_height = float(np.clip(p.lift_height + LIFT_HEIGHT_SD * rng.normal(), 0.075, 0.13))
        precision = p.precision_speed * math.exp(p.speed_variability * rng.normal())
        self.start = np.array([RIGHT_VIAL[0], RIGHT_VIAL[1], PegInsertionEnv.initial_pose[2]])
        self.above_start = np.array([RIGHT_VIAL[0], RIGHT_VIAL[1], self.via_height])
        self.transport_end = np.array(
            [*(LEFT_VIAL + p.placement_error * rng.normal(size=2)), self.via_height]
        )
        aligned = LEFT_VIAL + np.clip(0.0007 * rng.normal(size=2), -ALIGN_ERROR, ALIGN_ERROR)
        self.aligned = np.array([*aligned, ALIGN_HEIGHT])
        self.bottom = np.array([*aligned, rng.uniform(*FINAL_HEIGHT)])
        dwell, pause1, pause2 = rng.uniform(*START_DWELL), *rng.uniform(*VIA_PAUSE, size=2)
        lift = _segment_time(self.via_height - self.start[2], LIFT_SPEED_FRACTION * speed)
        align = _segment_time(float(np.linalg.norm(self.aligned - self.transport_end)), precision)
        insert = _segment_time(ALIGN_HEIGHT - self.bottom[2], precision)
        transport = self._transport_unit_peak() / speed
        # (duration, kind, from, to); "hold" does not move, "transport" follows the arc.
        segments = [
            (dwell, "hold", self.start, self.start),
            (lift, "line", self.start, self.above_start),
            (pause1, "hold", self.above_start, self.above_start),
            (transport, "transport", self.above_start, self.transport_end),
            (pause2, "hold", self.transport_end, self.transport_end),
            (align, "line", self.transport_end, self.aligned),
            (insert, "line", self.aligned, self.bottom),
        ]
        self.segments: list[tuple[float, float, str, np.ndarray, np.ndarray]] = []
        t = 0.0
        for duration, kind, a, b in segments:
            self.segments.append((t, float(duration), kind, a, b))
            t += float(duration)
        self.end = t

    def start_from(self, position: np.ndarray) -> None:
        """Start at ``position`` (3,) (m) instead of in the right vial: a straight move to
        the via point above it replaces the rest and the lift (the rest of the plan stays)."""
        self.start = np.asarray(position, dtype=float).copy()
        approach = _segment_time(
            float(np.linalg.norm(self.above_start - self.start)), APPROACH_SPEED
        )
        kept = [(d, kind, a, b) for _, d, kind, a, b in self.segments[2:]]
        segments = [(approach, "line", self.start, self.above_start), *kept]
        self.segments = []
        t = 0.0
        for duration, kind, a, b in segments:
            self.segments.append((t, float(duration), kind, a, b))
            t += float(duration)
        self.end = t

    def _arc(self, s: float, lowering: float, lateral_scale: float) -> np.ndarray:
        """Transport arc at path parameter s in [0, 1] (m): straight in x, lateral swing
        ``lateral sin(pi s)``, height profile ``1 - (2s - 1)^4`` up to the (lowered) apex."""
        a, b = self.above_start, self.transport_end
        apex = self.clearance - lowering
        position = a + (b - a) * s
        position[1] += self.lateral * lateral_scale * math.sin(math.pi * s)
        position[2] += (apex - self.via_height) * (1.0 - (2.0 * s - 1.0) ** 4)
        return position

    def _transport_unit_peak(self) -> float:
        """Peak tip speed (m/s) of the arc if the transport took 1 s."""
        u = np.linspace(0.0, 1.0, 401)
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
        s_rate = 30.0 * u**2 * (1.0 - u) ** 2
        a, b = self.above_start, self.transport_end
        d_ds = np.empty((len(u), 3))
        d_ds[:] = b - a
        d_ds[:, 1] += self.lateral * math.pi * np.cos(np.pi * s)
        d_ds[:, 2] += (self.clearance - self.via_height) * -8.0 * (2.0 * s - 1.0) ** 3
        return float(np.max(np.linalg.norm(d_ds, axis=1) * s_rate))

    def position(
        self, tau: float, lowering: float, lateral_scale: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Planned tip position (3,) at phase time ``tau`` (s) and the drift weights (3,) in
        [0, 1] (drift shows only mid-transport), with the haptic ``lowering`` of the apex (m)
        and ``lateral_scale`` of the swing (1 = as planned)."""
        for start, duration, kind, a, b in self.segments:
            if tau >= start + duration:
                continue
            u = max(tau - start, 0.0) / duration
            if kind == "transport":
                s = minimum_jerk(u)
                return self._arc(s, lowering, lateral_scale), np.full(3, math.sin(math.pi * s))
            return a + (b - a) * minimum_jerk(u), np.zeros(3)
        return self.bottom.copy(), np.zeros(3)


class _CirclePlan:
    """One planned circle demonstration in phase time (s)."""

    on_table = True
    """The tip slides on the table, which stops it."""

    def __init__(self, p: SubjectParams, speed: float, rng: np.random.Generator) -> None:
        self.radius = CIRCLE_RADIUS + p.radius_error * rng.normal()
        self.centre = CIRCLE_CENTER + p.centre_error * rng.normal(size=2)
        self.ellipse = rng.uniform(0.0, p.ellipse)
        self.ellipse_angle = rng.uniform(0.0, math.pi)
        self.direction = p.direction
        self.height = p.trace_height
        self.start_height = float(CircleTracingEnv.initial_pose[2])
        self.lift_height = rng.uniform(*LIFT_OFF_HEIGHT)
        self.dwell = rng.uniform(*START_DWELL)
        self.ramp = rng.uniform(*RAMP_TIME)
        self.omega = speed / CIRCLE_RADIUS
        slow_down_angle = 2.0 * math.pi * LAPS_REQUIRED + rng.uniform(*OVERSHOOT)
        self.cruise = max(slow_down_angle / self.omega - self.ramp / 2.0, 0.0)
        self.end = self.dwell + 2.0 * self.ramp + self.cruise
        self.approach_from: np.ndarray | None = None

    def start_from(self, position: np.ndarray) -> None:
        """Start at ``position`` (3,) (m): a straight move to the usual start point replaces
        the rest before the tracing."""
        self.approach_from = np.asarray(position, dtype=float).copy()
        first, _ = self.position(self.dwell, 0.0, 1.0)
        approach = _segment_time(float(np.linalg.norm(first - self.approach_from)), APPROACH_SPEED)
        self.end += approach - self.dwell
        self.dwell = approach

    def _angle_and_height(self, tau: float) -> tuple[float, float]:
        t = tau - self.dwell
        ramp, cruise, omega = self.ramp, self.cruise, self.omega
        if t < ramp:
            u = max(t, 0.0) / ramp
            z = self.start_height + (self.height - self.start_height) * minimum_jerk(u)
            return omega * ramp * _min_jerk_integral(u), z
        if t < ramp + cruise:
            return omega * (ramp / 2.0 + t - ramp), self.height
        u = min((t - ramp - cruise) / ramp, 1.0)
        angle = omega * (ramp / 2.0 + cruise + ramp * (u - _min_jerk_integral(u)))
        return angle, self.height + (self.lift_height - self.height) * minimum_jerk(u)

    def position(
        self, tau: float, lowering: float, lateral_scale: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Planned tip position (3,) at phase time ``tau`` (s) and the drift weights (3,) in
        [0, 1]: none vertically, the tip slides on the table (``lowering`` and
        ``lateral_scale`` are peg corrections, unused here)."""
        if self.approach_from is not None and tau < self.dwell:
            start, _ = self.position(self.dwell, lowering, lateral_scale)
            u = minimum_jerk(tau / self.dwell)
            return self.approach_from + (start - self.approach_from) * u, np.zeros(3)
        angle, z = self._angle_and_height(tau)
        theta = self.direction * angle
        r = self.radius * (1.0 + self.ellipse * math.cos(2.0 * (theta - self.ellipse_angle)))
        x = self.centre[0] + r * math.cos(theta)
        y = self.centre[1] + r * math.sin(theta)
        weight = minimum_jerk((tau - self.dwell) / self.ramp)
        return np.array([x, y, z]), np.array([weight, weight, 0.0])


PLANS: dict[str, type[_PegPlan | _CirclePlan]] = {PEG: _PegPlan, CIRCLE: _CirclePlan}
"""How a simulated subject plans a demonstration, per task (short name)."""
