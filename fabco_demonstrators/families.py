"""Feasible demonstrations of shapes the project's scripted demonstrator does not make.

Each family draws demonstrations of one shape with seeded parameters; every generator returns
the noisy poses a motion-capture system would record (0.3 mm white noise on the positions),
and :func:`clean_family` the same demonstrations without noise (the ground truth the label
checks compare with). Positions follow minimum-jerk time laws, so every demonstration starts
and ends at rest; peak speeds stay below 0.8x the robot's 0.25 m/s limit, accelerations below
its 1 m/s^2 limit. Nothing here was tuned on policy results. The benchmarks train and
evaluate policies on them (``benchmarks/labels.py families``, ``benchmarks/corner_families.py``).

Peg insertion (tip from the right vial, z = 0.02 m, over the wall into the left vial):

- ``lift-cross-descend``: straight up out of the right vial to ``wall + clearance``, stop,
  straight across, stop, straight down into the left vial; every leg a minimum-jerk move.
  Clearance 20-50 mm over the 150 mm wall, peak speeds 0.10-0.20 m/s.
- ``arc``: one continuous minimum-jerk motion along a path of straight legs joined by round
  arcs (radius 40-70 mm): up out of the vial, an arc over the wall through a via point
  swung up to 30 mm sideways, down into the other vial. No stops at the corners.
- ``via-spline``: a clamped cubic spline in time through five via points (out of the vial,
  two over the wall at random y, above the goal, into the goal), each leg timed by its
  length, with straight vertical legs through the vial mouths.

Peg insertion, the last corner close above the goal (:data:`CORNER_FAMILIES`,
:func:`peg_corner`): over the wall, down to a point 30-60 mm from the goal's axis at the
corner height (15-35 mm above the rim), a level approach from that side to above the axis,
then straight down to the bottom, where the demonstrator holds still for
:data:`FINAL_HOLD` s. The corner is either a stop (``stop``: the approach ends at rest, a
pause of 0-0.6 s, then the descent) or taken in one motion (``round``: a 5-10 mm arc at a
speed whose centripetal acceleration stays within 0.8 m/s^2). Unlike the other families,
the transport's 30 mm arcs over the wall at up to 0.2 m/s can exceed the 1 m/s^2
acceleration limit (v^2/r up to 1.33 m/s^2).

Circle tracing (five laps of the 80 mm circle drawn on the table, from the env's start):

- ``ease``: speeds up over 3 s, cruises at 0.15-0.19 m/s, slows down over the last quarter
  lap; in either direction, tip 1-4 mm over the table.
- ``wobble``: 0.14-0.18 m/s after a 1 s ramp, the radius wobbling by up to 4 mm at 2-3 cycles per
  lap and the centre off by up to 3 mm, clockwise.
- ``pace``: counter-clockwise, the speed swinging by 15-30 % around 0.13-0.16 m/s
  twice per lap.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fabco_envs.circle_tracing import CIRCLE_RADIUS, CircleTracingEnv
from fabco_envs.peg_insertion import (
    LEFT_VIAL,
    OBSTACLE_HEIGHT,
    RIGHT_VIAL,
    VIAL_HEIGHT,
    PegInsertionEnv,
)

FPS = 20.0
JITTER = 0.0003
"""Motion-capture noise: std of the white noise on every position component (m)."""
PEG_START = PegInsertionEnv.initial_pose[:3]
PEG_BOTTOM = 0.02
"""Final tip height in the left vial (m): 40 mm below its rim."""
VIAL_EXIT = 0.075
"""Height (m) up to which the peg moves along the vial's axis (15 mm above the rim)."""
PEAK_SPEED = (0.10, 0.20)
"""Range of the demonstrations' peak speeds (m/s)."""


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk time scaling s(u) = 10u^3 - 15u^4 + 6u^5 on u in [0, 1] (clipped)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _poses(positions: np.ndarray) -> np.ndarray:
    return np.hstack([positions, np.zeros((len(positions), 3))])


def _move(a: np.ndarray, b: np.ndarray, peak_speed: float) -> np.ndarray:
    """A straight minimum-jerk move a -> b (3,) with the given peak speed, sampled at FPS
    (both ends included)."""
    distance = float(np.linalg.norm(b - a))
    duration = max(1.875 * distance / peak_speed, 0.5)
    u = np.arange(0.0, duration + 0.5 / FPS, 1.0 / FPS) / duration
    return a + np.outer(min_jerk(u), b - a)


def _along(path: np.ndarray, peak_speed: float) -> np.ndarray:
    """Positions along a dense polyline (N, 3) under one minimum-jerk law in arc length."""
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    duration = 1.875 * length[-1] / peak_speed
    u = np.arange(0.0, duration + 0.5 / FPS, 1.0 / FPS) / duration
    s = min_jerk(u) * length[-1]
    return np.column_stack([np.interp(s, length, path[:, i]) for i in range(3)])


def _filleted(corners: np.ndarray, radius: float, step: float = 0.0005) -> np.ndarray:
    """A dense path (N, 3) through ``corners`` with each inner corner rounded by a circular
    arc of ``radius`` (m), tangent to both legs."""
    points = [corners[0]]
    for i in range(1, len(corners) - 1):
        a, c, b = corners[i - 1], corners[i], corners[i + 1]
        u, v = (a - c) / np.linalg.norm(a - c), (b - c) / np.linalg.norm(b - c)
        half = np.arccos(np.clip(u @ v, -1.0, 1.0)) / 2.0
        cut = min(radius / np.tan(half), 0.45 * np.linalg.norm(a - c), 0.45 * np.linalg.norm(b - c))
        r = cut * np.tan(half)
        start, end = c + u * cut, c + v * cut
        bisector = (u + v) / np.linalg.norm(u + v)
        centre = c + bisector * (r / np.sin(half))
        e0, e1 = start - centre, end - centre
        angle = np.arccos(np.clip(e0 @ e1 / (r * r), -1.0, 1.0))
        normal = np.cross(e0, e1)
        normal /= np.linalg.norm(normal)
        for theta in np.linspace(0.0, angle, max(int(angle * r / step), 2)):
            # Rodrigues' rotation of e0 (perpendicular to the normal) by theta.
            points.append(centre + e0 * np.cos(theta) + np.cross(normal, e0) * np.sin(theta))
    points.append(corners[-1])
    dense = [points[0]]
    for p, q in zip(points[:-1], points[1:], strict=True):
        n = max(int(np.linalg.norm(q - p) / step), 1)
        dense.extend(p + np.outer(np.arange(1, n + 1) / n, q - p))
    return np.array(dense)


def peg_lift_cross_descend(rng: np.random.Generator) -> np.ndarray:
    height = OBSTACLE_HEIGHT + rng.uniform(0.02, 0.05)
    speed = rng.uniform(*PEAK_SPEED)
    top_right = np.array([RIGHT_VIAL[0], RIGHT_VIAL[1], height])
    top_left = np.array([LEFT_VIAL[0], LEFT_VIAL[1], height])
    bottom = np.array([LEFT_VIAL[0], LEFT_VIAL[1], PEG_BOTTOM])
    legs = [
        _move(PEG_START, top_right, 0.75 * speed),
        _move(top_right, top_left, speed)[1:],
        _move(top_left, bottom, 0.75 * speed)[1:],
    ]
    return _poses(np.vstack(legs))


def peg_arc(rng: np.random.Generator) -> np.ndarray:
    height = OBSTACLE_HEIGHT + rng.uniform(0.02, 0.05)
    radius = rng.uniform(0.04, 0.07)
    corners = np.array(
        [
            PEG_START,
            [RIGHT_VIAL[0], RIGHT_VIAL[1], height],
            [0.0, rng.uniform(-0.03, 0.03), height + rng.uniform(0.0, 0.02)],
            [LEFT_VIAL[0], LEFT_VIAL[1], height],
            [LEFT_VIAL[0], LEFT_VIAL[1], PEG_BOTTOM],
        ]
    )
    # The rounded corners must not leave the vials' axes below VIAL_EXIT.
    radius = min(radius, height - VIAL_EXIT)
    return _poses(_along(_filleted(corners, radius), rng.uniform(0.12, 0.18)))


def peg_via_spline(rng: np.random.Generator) -> np.ndarray:
    from scipy.interpolate import CubicSpline

    height = OBSTACLE_HEIGHT + rng.uniform(0.025, 0.05)
    exit_right = np.array([RIGHT_VIAL[0], RIGHT_VIAL[1], VIAL_EXIT])
    exit_left = np.array([LEFT_VIAL[0], LEFT_VIAL[1], VIAL_EXIT])
    via = np.array(
        [
            exit_right,
            [0.06, rng.uniform(-0.03, 0.03), height],
            [-0.06, rng.uniform(-0.03, 0.03), height],
            exit_left,
        ]
    )
    speed = rng.uniform(*PEAK_SPEED)
    lift = _move(PEG_START, exit_right, 0.6 * speed)
    # Leg durations by length at a mean speed of half the peak, then sampled densely and
    # re-timed by a minimum-jerk law so the spline starts and ends at rest.
    lengths = np.linalg.norm(np.diff(via, axis=0), axis=1)
    knots = np.concatenate([[0.0], np.cumsum(lengths)])
    spline = CubicSpline(knots, via, bc_type="clamped")
    dense = spline(np.linspace(0.0, knots[-1], 2000))
    transport = _along(dense, speed)[1:]
    descend = _move(exit_left, np.array([*LEFT_VIAL, PEG_BOTTOM]), 0.6 * speed)[1:]
    return _poses(np.vstack([lift, transport, descend]))


CORNER_HEIGHTS = (0.015, 0.035)
"""Range of the last corner's height above the goal vial's rim (m)."""
CORNER_DISTANCE = (0.03, 0.06)
"""Range of the level approach's length: its start's distance from the goal's axis (m)."""
CORNER_PAUSE = (0.0, 0.6)
"""Range of the pause at a ``stop`` corner (s)."""
CORNER_RADIUS = (0.005, 0.010)
"""Range of the arc of a ``round`` corner (m)."""
CORNER_ACCEL = 0.8
"""Centripetal acceleration (m/s^2) a ``round`` corner's speed keeps within."""
CORNERS = ("stop", "round")
FINAL_HOLD = 0.3
"""Time (s) a corner family's demonstrator holds still at the bottom before letting go."""


def peg_corner(
    rng: np.random.Generator,
    height: float | None = None,
    azimuth: float | None = None,
    corner: str | None = None,
) -> np.ndarray:
    """A peg demonstration whose last corner lies ``height`` (m) above the goal's rim (drawn
    from :data:`CORNER_HEIGHTS` when None), approached level from the direction ``azimuth``
    (rad about the goal's axis, 0 = from +x, the wall's side; drawn uniformly when None),
    with a ``stop`` or ``round`` corner (drawn when None); module docstring."""
    height = rng.uniform(*CORNER_HEIGHTS) if height is None else height
    azimuth = rng.uniform(0.0, 2.0 * np.pi) if azimuth is None else azimuth
    corner = CORNERS[int(rng.integers(2))] if corner is None else corner
    if corner not in CORNERS:
        raise ValueError(f"corner must be one of {CORNERS}, got {corner!r}")
    speed = rng.uniform(*PEAK_SPEED)
    distance = rng.uniform(*CORNER_DISTANCE)
    top = OBSTACLE_HEIGHT + rng.uniform(0.02, 0.05)
    y = rng.uniform(-0.03, 0.03)
    z = VIAL_HEIGHT + height
    exit_right = np.array([*RIGHT_VIAL, VIAL_EXIT])
    approach = np.array([*(LEFT_VIAL + distance * np.array([np.cos(azimuth), np.sin(azimuth)])), z])
    above = np.array([*LEFT_VIAL, z])
    bottom = np.array([*LEFT_VIAL, PEG_BOTTOM])
    over = np.array([exit_right, [0.05, y, top], [-0.05, y, top], approach])
    legs = [_move(PEG_START, exit_right, 0.6 * speed), _along(_filleted(over, 0.03), speed)[1:]]
    if corner == "stop":
        pause = np.repeat(above[None], round(rng.uniform(*CORNER_PAUSE) * FPS), axis=0)
        legs += [
            _move(approach, above, 0.6 * speed)[1:],
            pause,
            _move(above, bottom, 0.6 * speed)[1:],
        ]
    else:
        radius = rng.uniform(*CORNER_RADIUS)
        low = min(0.6 * speed, float(np.sqrt(CORNER_ACCEL * radius)))
        legs.append(_along(_filleted(np.array([approach, above, bottom]), radius), low)[1:])
    legs.append(np.repeat(bottom[None], round(FINAL_HOLD * FPS), axis=0))
    return _poses(np.vstack(legs))


CORNER_FAMILIES: dict[str, Callable[[np.random.Generator], np.ndarray]] = {
    "corner-stop": lambda rng: peg_corner(rng, corner="stop"),
    "corner-round": lambda rng: peg_corner(rng, corner="round"),
}
"""The peg corner families, every height and approach direction drawn per demonstration."""


def _circle(
    rng: np.random.Generator,
    angle_of_time: Callable[[np.ndarray], np.ndarray],
    duration: float,
    radius: Callable[[np.ndarray], np.ndarray],
    centre: np.ndarray,
    height: float,
) -> np.ndarray:
    start = CircleTracingEnv.initial_pose[:3]
    t = np.arange(0.0, duration + 0.5 / FPS, 1.0 / FPS)
    angle = angle_of_time(t)
    ring = np.column_stack(
        [
            centre[0] + radius(angle) * np.cos(angle),
            centre[1] + radius(angle) * np.sin(angle),
            np.full_like(angle, height),
        ]
    )
    touch = _move(start, ring[0], 0.05)
    lift = _move(ring[-1], ring[-1] + [0.0, 0.0, 0.02], 0.05)[1:]
    return _poses(np.vstack([touch[:-1], ring, lift]))


LAPS = 5.15
"""Laps each circle demonstration traces (five plus a little, so the fifth completes)."""


def circle_ease(rng: np.random.Generator) -> np.ndarray:
    speed = rng.uniform(0.15, 0.19)
    law, duration = _ramped_angle(
        lambda a: np.full_like(a, speed / CIRCLE_RADIUS), rng.choice([-1.0, 1.0]), 3.0, np.pi / 2
    )
    return _drawn_circle(rng, law, duration)


def _drawn_circle(
    rng: np.random.Generator, law: Callable[[np.ndarray], np.ndarray], duration: float
) -> np.ndarray:
    """:func:`_circle` on the drawn circle (its radius, centred), 1-4 mm over the table."""
    return _circle(
        rng,
        law,
        duration,
        lambda a: np.full_like(a, CIRCLE_RADIUS),
        np.zeros(2),
        rng.uniform(0.001, 0.004),
    )


def _ramped_angle(
    speed_of_angle: Callable[[np.ndarray], np.ndarray],
    direction: float,
    ramp_up: float = 1.0,
    ramp_down: float = 0.5,
) -> tuple[Callable[[np.ndarray], np.ndarray], float]:
    """Angle law (rad over time) at the angular pace ``speed_of_angle`` (rad/s as a function
    of the angle), scaled by a minimum-jerk ramp-up over ``ramp_up`` seconds and ramp-down
    over the last ``ramp_down`` radians (never below 0.1x, so it ends in finite time);
    integrated numerically. Returns (law, duration)."""
    total = 2 * np.pi * LAPS
    dt = 1e-3
    angles, times, a, t = [0.0], [0.0], 0.0, 0.0
    while a < total:
        ramp = min(min_jerk(np.array(t / ramp_up)), min_jerk(np.array((total - a) / ramp_down)))
        a += float(speed_of_angle(np.array(a))) * max(ramp, 0.1) * dt
        t += dt
        angles.append(a)
        times.append(t)
    times, angles = np.array(times), np.minimum(np.array(angles), total)
    return (lambda s: direction * np.interp(s, times, angles)), float(times[-1])


def circle_wobble(rng: np.random.Generator) -> np.ndarray:
    speed = rng.uniform(0.14, 0.18)
    amplitude, cycles, phase = rng.uniform(0.002, 0.004), rng.integers(2, 4), rng.uniform(0, 6.3)
    law, duration = _ramped_angle(lambda a: np.full_like(a, speed / CIRCLE_RADIUS), -1.0)
    return _circle(
        rng,
        law,
        duration,
        lambda a: CIRCLE_RADIUS + amplitude * np.sin(cycles * a + phase),
        rng.uniform(-0.003, 0.003, 2),
        rng.uniform(0.001, 0.004),
    )


def circle_pace(rng: np.random.Generator) -> np.ndarray:
    mean, swing, phase = rng.uniform(0.13, 0.16), rng.uniform(0.15, 0.3), rng.uniform(0, 6.3)
    law, duration = _ramped_angle(
        lambda a: mean * (1.0 + swing * np.sin(2.0 * a + phase)) / CIRCLE_RADIUS, 1.0
    )
    return _drawn_circle(rng, law, duration)


FAMILIES: dict[str, dict[str, Callable[[np.random.Generator], np.ndarray]]] = {
    "fabco/PegInsertion-v0": {
        "lift-cross-descend": peg_lift_cross_descend,
        "arc": peg_arc,
        "via-spline": peg_via_spline,
        **CORNER_FAMILIES,
    },
    "fabco/CircleTracing-v0": {
        "ease": circle_ease,
        "wobble": circle_wobble,
        "pace": circle_pace,
    },
}


def clean_family(
    env_id: str, family: str | Callable[[np.random.Generator], np.ndarray], n: int, seed: int = 0
) -> list[np.ndarray]:
    """Demonstrations 0..n-1 of a family (its name in :data:`FAMILIES`, or a generator
    taking a ``numpy`` Generator) without noise, each (T, 6) poses in m/rad at 20 Hz;
    demonstration i is drawn from ``default_rng((seed, i))``."""
    make = FAMILIES[env_id][family] if isinstance(family, str) else family
    return [make(np.random.default_rng((seed, i))) for i in range(n)]


def family(
    env_id: str, family: str | Callable[[np.random.Generator], np.ndarray], n: int, seed: int = 0
) -> list[np.ndarray]:
    """:func:`clean_family` with motion-capture noise (:data:`JITTER`) on the positions;
    the noise of demonstration i comes from ``default_rng((seed, i, 1))``."""
    noisy = []
    for i, poses in enumerate(clean_family(env_id, family, n, seed)):
        poses = poses.copy()
        poses[:, :3] += np.random.default_rng((seed, i, 1)).normal(0.0, JITTER, (len(poses), 3))
        poses[:, 2] = np.maximum(poses[:, 2], 0.0)
        noisy.append(poses)
    return noisy
