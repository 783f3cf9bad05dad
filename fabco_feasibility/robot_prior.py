"""What is known about the robot, as structure beside the learned dynamics models.

Learned dynamics models extrapolate smoothly: given a demonstrated step twice as fast as the
robot can move, the IDM proposes a larger command and the FDM, far outside its data,
predicts a larger motion — and the step looks feasible. The robot's limits are known, so a
demonstrated step is also compared with the nearest step the robot could make
(:func:`project_onto_limits`):

1. acceleration: the predicted velocity may differ from the previous step's velocity
   (``p_t - p_{t-1}``) by at most ``accel * dt`` (linear and angular, on the norms);
2. speed: the predicted linear / angular velocity norms are capped at the speed limits.

Where the robot can go is checked explicitly (:func:`reach_excess`): a pose past the box the
robot operates in is infeasible however the networks extrapolate, scored on its own scale
``sigma_reach`` (see :mod:`fabco_dynamics.models`).

Angular motion is handled as the world-frame rotation ``w dt ~= E(euler) d_euler``
(:func:`fabco_envs.robot.euler_rate_matrix`; back with
:func:`fabco_envs.robot.angular_velocity_to_euler_rates`). ``slack`` widens every limit a
little, so the robot's own motion (which meets the limits exactly) is never clipped by
numerical noise.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from fabco_envs.robot import (
    RobotLimits,
    angular_velocity_to_euler_rates,
    clip_norm,
    wrap_angle,
)

DEFAULT_SLACK = 0.05
"""Relative margin on the speed and acceleration limits."""
REACH_TOLERANCE = 0.002
"""Poses this close (m) past the box count as inside (the robot presses about that far into
its soft joint limits and the table)."""


def _to_world(euler: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``E(euler) @ d`` row by row: Euler changes ``d`` (..., T, 3) at the angles ``euler``
    (T, 3) -> world rotations (..., T, 3)."""
    c, s = np.cos(euler[:, 1:]), np.sin(euler[:, 1:])
    cp, cy, sp, sy = c[:, 0], c[:, 1], s[:, 0], s[:, 1]
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([cy * cp * x - sy * y, sy * cp * x + cy * y, z - sp * x], axis=-1)


def _limit(
    predicted: np.ndarray,
    previous: np.ndarray,
    speed: float | np.ndarray,
    accel: float | np.ndarray,
) -> np.ndarray:
    """Clip per-step displacements (..., 3): change vs ``previous`` <= accel, norm <= speed
    (limits broadcast as in :func:`fabco_envs.robot.clip_norm`).

    The order differs from the robot's own :func:`fabco_envs.robot.limit_twist` on purpose:
    a demonstrated previous step may itself break the speed limit, so the speed cap comes
    last to hold whatever ``previous`` is.
    """
    change = clip_norm(predicted - previous, accel)
    return clip_norm(previous + change, speed)


def project_onto_limits(
    poses: np.ndarray,
    delta_prev: np.ndarray,
    delta_pred: np.ndarray,
    limits: RobotLimits,
    dt: float,
    slack: float = DEFAULT_SLACK,
) -> np.ndarray:
    """Project per-step pose changes onto what the robot can do after its previous step.

    Args:
        poses: p_t (T, 6), m and rad.
        delta_prev: p_t - p_{t-1} (T, 6), angles wrapped.
        delta_pred: the step to project, p_{t+1} - p_t (T, 6), angles wrapped.
        limits: the robot's speed and acceleration limits.
        dt: step period (s).
        slack: relative margin on the limits.

    Returns:
        The limited pose changes (T, 6): a step's linear or angular part within both its
        caps as it is (what the robot can make is its own projection), the others as
        :func:`_limit` clips them.
    """
    euler = poses[:, 3:]
    # Both steps (the one to project, then the previous) as (2, T, 2, 3): each step's linear
    # part and its world-frame rotation as two rows, each clipped to its own limits in one pass.
    steps = np.stack([delta_pred, delta_prev]).reshape(2, len(poses), 2, 3)
    steps[:, :, 1] = _to_world(euler, steps[:, :, 1])
    # Speed and acceleration caps (2, 2, 1) on a step's linear / angular part, per step.
    rates = np.array(
        [
            [[limits.max_linear_speed], [limits.max_angular_speed]],
            [[limits.max_linear_accel * dt], [limits.max_angular_accel * dt]],
        ]
    )
    caps = rates * dt * (1.0 + slack)
    squared = np.square(caps[:, :, 0])
    fits = (np.square(steps[0]).sum(axis=-1) <= squared[0]) & (
        np.square(steps[0] - steps[1]).sum(axis=-1) <= squared[1]
    )
    out = np.array(delta_pred, dtype=np.float64)
    if fits.all():
        return out
    limited = _limit(steps[0], steps[1], caps[0], caps[1])
    linear, angular = ~fits[:, 0], ~fits[:, 1]
    out[linear, :3] = limited[linear, 0]
    out[angular, 3:] = angular_velocity_to_euler_rates(euler[angular], limited[angular, 1])
    return out


def reach_excess(
    positions: np.ndarray, reach: np.ndarray, tolerance: float = REACH_TOLERANCE
) -> np.ndarray:
    """Per-axis distance (T, 3) in m by which positions (T, 3) lie past the box ``reach``
    (2, 3: min and max corners) grown by ``tolerance``; 0 inside."""
    return np.maximum(
        0.0, np.maximum(reach[0] - tolerance - positions, positions - reach[1] - tolerance)
    )


SERVO_TIME_CONSTANT = 0.01
"""Time constant (s) of the simulated robot's joint velocity servos (2 kg effective mass,
200 N s/m gain): with the command lag it makes the robot's response from command to motion
close to one first-order lag of ``lag + SERVO_TIME_CONSTANT``."""


def response_time_constant(limits: RobotLimits) -> float:
    """The v0 robot's response from command to motion as one first-order lag (s): its
    command lag plus :data:`SERVO_TIME_CONSTANT` (a task can name its own,
    :attr:`fabco_envs.tasks.TaskSpec.response_time_constant`)."""
    return limits.lag + SERVO_TIME_CONSTANT


def lag_inverted_twist(poses: np.ndarray, dt: float, time_constant: float) -> np.ndarray:
    """The commanded twists (T, 6) that make a first-order-lag robot reproduce ``poses``.

    The robot starts at rest; over step t it receives the constant command ``c_t`` and its
    velocity ``v`` follows ``dv/dt = (c_t - v) / time_constant``, so with
    ``a = exp(-dt / time_constant)`` and ``b = time_constant (1 - a)``:

        p_{t+1} - p_t = c_t (dt - b) + v_t b,        v_{t+1} = c_t + (v_t - c_t) a,

    solved for ``c_t`` step by step. After the last pose the robot is at rest
    (``p_T = p_{T-1}``), as in :meth:`fabco_dynamics.models.DynamicsModels.feasibility`.
    Rotations use the world-frame increments ``E(euler) d_euler``. Noise on the poses is
    amplified by about ``1 / (dt - b)`` (x62 at 20 Hz and 60 ms): smooth noisy poses first.

    Args:
        poses: (T, 6) m and rad at period ``dt`` (s).
        dt: step period (s).
        time_constant: the lag (s), e.g. :func:`response_time_constant`; 0: none (the
            finite-difference twist).

    Returns:
        (T, 6) twists, m/s and rad/s (world-frame angular velocity).
    """
    poses = np.asarray(poses, dtype=float)
    padded = np.vstack([poses, poses[-1:]])
    steps = np.diff(padded, axis=0)
    steps[:, 3:] = np.angle(np.exp(1j * steps[:, 3:]))
    steps[:, 3:] = _to_world(padded[:-1, 3:], steps[:, 3:])
    a = float(np.exp(-dt / time_constant)) if time_constant > 0 else 0.0  # 0: no lag
    b = time_constant * (1.0 - a)
    commands = np.empty_like(steps)
    velocity = np.zeros(6)
    for t, step in enumerate(steps):
        command = (step - velocity * b) / (dt - b)
        commands[t] = command
        velocity = command + (velocity - command) * a
    return commands


def lag_lead(velocities: np.ndarray, dt: float, time_constant: float) -> np.ndarray:
    """The commands (T, A) that make a first-order-lag robot move at ``velocities`` (T, A).

    Inverts ``dv/dt = (c - v) / time_constant`` with a forward difference,

        c_t = v_t + time_constant (v_{t+1} - v_t) / dt,

    the robot holding its last velocity after the end (``v_T = v_{T-1}``). For labels that
    follow the demonstrated motion without the robot's lag (``docs/labels.md``: the IDM's
    labels trail the commands that reproduce a demonstration by about the lag); units are
    those of ``velocities`` (m/s, rad/s), ``dt`` and ``time_constant`` in s.
    """
    velocities = np.asarray(velocities, dtype=float)
    if velocities.ndim != 2 or not dt > 0 or not time_constant >= 0:
        raise ValueError("velocities must be (T, A), dt > 0 and time_constant >= 0")
    change = np.diff(velocities, axis=0, append=velocities[-1:])
    return velocities + (time_constant / dt) * change


COMMAND_SMOOTHING = (9, 3)
"""Savitzky-Golay window (frames) and polynomial order with which
:func:`demonstration_commands` smooths the demonstrated positions: the lag's inverse
amplifies motion-capture noise about 60 times (:func:`lag_inverted_twist`)."""


def smooth_positions(poses: np.ndarray) -> np.ndarray:
    """A float copy of ``poses`` (T, 6) whose positions are smoothed with
    :data:`COMMAND_SMOOTHING` (``mode="nearest"``); unsmoothed when T is below the window."""
    smooth = np.array(poses, dtype=float)
    window, order = COMMAND_SMOOTHING
    if len(smooth) >= window:
        smooth[:, :3] = savgol_filter(smooth[:, :3], window, order, axis=0, mode="nearest")
    return smooth


def retime_to_limits(
    poses: np.ndarray, limits: RobotLimits, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrated path (T, 6) retimed so that no step is faster than the speed limits.

    Step k, ``p_k -> p_{k+1}``, moves at ``v_k = |x_{k+1} - x_k| / dt`` and, as a world-frame
    rotation, ``w_k = |E(euler_k) (euler_{k+1} - euler_k)| / dt``; it is stretched to last
    ``dt / s_k`` with

        s_k = min(1, v_max / v_k, w_max / w_k),

    and the path is sampled every ``dt`` along the stretched time axis (linear interpolation,
    angles unwrapped first; the last pose is kept). Steps within the limits keep their
    timing, so a feasible demonstration comes back unchanged; a too-fast one keeps its path
    and runs at the limits where it was faster. Accelerations are not limited.

    Args:
        poses: (T, 6) m and rad at period ``dt`` (s).
        limits: the robot's speed limits.
        dt: step period (s).

    Returns:
        The retimed poses (T', 6), T' >= T, and each one's fractional index into ``poses``
        (T',), e.g. to carry per-step values over.
    """
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 6 or not len(poses):
        raise ValueError(f"poses: expected a pose sequence (T, 6) in m and rad, got {poses.shape}")
    unwrapped = poses.copy()
    unwrapped[:, 3:] = np.unwrap(poses[:, 3:], axis=0)
    steps = np.diff(unwrapped, axis=0)
    speed = np.linalg.norm(steps[:, :3], axis=1) / dt
    turn = np.linalg.norm(_to_world(unwrapped[:-1, 3:], steps[:, 3:]), axis=1) / dt
    with np.errstate(divide="ignore"):
        share = np.minimum(
            1.0,
            np.minimum(limits.max_linear_speed / speed, limits.max_angular_speed / turn),
        )
    if np.all(share == 1.0):
        return poses.copy(), np.arange(len(poses), dtype=float)
    times = np.concatenate([[0.0], np.cumsum(dt / share)])
    sampled = np.append(np.arange(0.0, times[-1], dt), times[-1])
    source = np.interp(sampled, times, np.arange(len(poses), dtype=float))
    retimed = np.column_stack([np.interp(sampled, times, unwrapped[:, i]) for i in range(6)])
    retimed[:, 3:] = wrap_angle(retimed[:, 3:])
    return retimed, source


def demonstration_commands(
    poses: np.ndarray, limits: RobotLimits, dt: float, time_constant: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commands that make the robot trace a demonstrated path at the speed it can reach,
    without a learned model (``docs/labels.md``).

    The positions are smoothed (:func:`smooth_positions`, where the demonstration is long
    enough), the path is retimed to the speed limits (:func:`retime_to_limits`) and the
    robot's lag is inverted on it (:func:`lag_inverted_twist`; ``time_constant`` (s) of the
    robot's response, None: :func:`response_time_constant`, the v0 robot's;
    the arm's is :attr:`fabco_envs.tasks.TaskSpec.response_time_constant`). For a feasible
    demonstration these are the commands that reproduce it; for a too-fast one, the commands
    that follow its path at the limits.

    Returns:
        The retimed poses (T', 6) the commands belong to (the policy's states), the commands
        (T', 6) in m/s and rad/s (world-frame angular velocity), and each retimed pose's
        fractional index into ``poses`` (T',).
    """
    states, source = retime_to_limits(smooth_positions(poses), limits, dt)
    if time_constant is None:
        time_constant = response_time_constant(limits)
    return states, lag_inverted_twist(states, dt, time_constant), source
