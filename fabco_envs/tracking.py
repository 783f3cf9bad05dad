"""Reference trajectories and the tracking policy pi_track that follows them.

Robot data for the dynamics models comes from the robot tracking random references
(:func:`random_reference`): waypoints sampled in (and a little beyond) the workspace,
joined by a shape-preserving (PCHIP) spline, with segment speeds drawn from slow to twice
the robot's speed limit, so that saturation is in the data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation

from fabco_envs.robot import RobotLimits, euler_rates_to_angular_velocity, wrap_angle

ROBOT_DATA_MAX_ANGLE = 0.35
"""Bound (rad) of the roll, pitch and yaw of random references. The learned residual grows
for orientations past it (large tool rotations score lower than translations); wider
references push the arm to its joint ranges' ends, where the kinematic estimator's follower
and the arm's controller part (``docs/decisions/0002-one-definition-of-feasible.md``)."""


def minimum_jerk(u: float | np.ndarray) -> float | np.ndarray:
    """Minimum-jerk time scaling ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` of a point-to-point move.

    ``u`` is the fraction of the move's duration, clamped to [0, 1] (a float or an array);
    ``s`` rises from 0 to 1 with zero velocity and acceleration at both ends, and peaks in
    speed at ``u = 0.5`` with 1.875 times the mean speed.
    """
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass(frozen=True)
class ReferenceTrajectory:
    """A pose trajectory interpolated through timed waypoints.

    Attributes:
        times: waypoint times (N,), s, strictly increasing from 0.
        waypoints: waypoint poses (N, 6) ``[x, y, z, roll, pitch, yaw]`` (m, rad; the angles
            are unwrapped along the path so the interpolant never jumps at +-pi).
        kind: ``"cubic"``, a clamped cubic spline (smooth, starts and ends at rest, may
            overshoot between waypoints), or ``"pchip"`` (shape-preserving, never overshoots:
            for paths that pass close to obstacles).
    """

    times: np.ndarray
    waypoints: np.ndarray
    kind: str = "cubic"

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        waypoints = np.asarray(self.waypoints, dtype=float)
        if times.ndim != 1 or len(times) < 2 or np.any(np.diff(times) <= 0):
            raise ValueError("times must be a strictly increasing 1-D array of >= 2 entries")
        if waypoints.shape != (len(times), 6) or not np.all(np.isfinite(waypoints)):
            raise ValueError(f"waypoints must be finite with shape ({len(times)}, 6)")
        waypoints = waypoints.copy()
        waypoints[:, 3:] = np.unwrap(waypoints[:, 3:], axis=0)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "waypoints", waypoints)
        if self.kind == "cubic":
            spline = CubicSpline(times, waypoints, bc_type="clamped")
        elif self.kind == "pchip":
            spline = PchipInterpolator(times, waypoints)
        else:
            raise ValueError(f"kind must be 'cubic' or 'pchip', got {self.kind!r}")
        object.__setattr__(self, "_spline", spline)

    @classmethod
    def through(
        cls,
        waypoints: np.ndarray,
        speed: float,
        angular_speed: float = 0.5,
        min_segment: float = 0.2,
        kind: str = "pchip",
    ) -> ReferenceTrajectory:
        """Time waypoints (N, 6) by distance: each segment takes the longest of
        ``distance / speed`` (m, m/s), ``rotation / angular_speed`` (rad, rad/s) and
        ``min_segment`` (s)."""
        waypoints = np.asarray(waypoints, dtype=float)
        steps = np.diff(waypoints, axis=0)
        distance = np.linalg.norm(steps[:, :3], axis=1)
        rotation = np.abs(wrap_angle(steps[:, 3:])).max(axis=1)
        durations = np.maximum.reduce(
            [distance / speed, rotation / angular_speed, np.full(len(steps), min_segment)]
        )
        return cls(np.concatenate([[0.0], np.cumsum(durations)]), waypoints, kind)

    @property
    def duration(self) -> float:
        """Length of the trajectory (s)."""
        return float(self.times[-1])

    def pose(self, t: float | np.ndarray) -> np.ndarray:
        """Pose(s) at time(s) ``t`` (s), clamped to the ends; angles wrapped to (-pi, pi]."""
        pose = self._spline(np.clip(t, 0.0, self.duration))
        pose[..., 3:] = wrap_angle(pose[..., 3:])
        return pose

    def twist(self, t: float) -> np.ndarray:
        """Reference twist at time ``t``: linear velocity (m/s) and world angular velocity
        (rad/s); zero outside ``[0, duration]``."""
        if not 0.0 <= t <= self.duration:
            return np.zeros(6)
        rate = self._spline(t, 1)
        euler = self._spline(t)[3:]
        return np.concatenate([rate[:3], euler_rates_to_angular_velocity(euler, rate[3:])])

    def sample(self, fps: float) -> np.ndarray:
        """Poses at ``fps`` from t = 0 to the end, (T, 6)."""
        return self.pose(np.arange(0.0, self.duration + 0.5 / fps, 1.0 / fps))


class TrackingPolicy:
    """pi_track: feed-forward reference twist plus proportional pose feedback.

    ``action = twist_ref(t) + gain * error(pose_ref(t), pose)`` where the orientation error is
    the rotation vector of ``R_ref R^T`` (world frame). Call :meth:`reset` per episode and
    then once per control step with the observed pose; time advances by ``dt`` per call.
    """

    def __init__(self, reference: ReferenceTrajectory, dt: float = 0.05, gain: float = 4.0):
        if gain < 0 or dt <= 0:
            raise ValueError(f"gain must be >= 0 and dt > 0, got gain={gain}, dt={dt}")
        self.reference = reference
        self.dt = dt
        self.gain = gain
        self.step_index = 0

    def reset(self) -> None:
        """Restart at t = 0."""
        self.step_index = 0

    @property
    def time(self) -> float:
        """Time of the next action (s)."""
        return self.step_index * self.dt

    def __call__(self, pose: np.ndarray) -> np.ndarray:
        """The twist (6,) to command at the current time for the observed pose (6,)."""
        t = self.time
        target = self.reference.pose(t + self.dt)
        position_error = target[:3] - pose[:3]
        rotation_error = (
            Rotation.from_euler("xyz", target[3:]) * Rotation.from_euler("xyz", pose[3:]).inv()
        ).as_rotvec()
        self.step_index += 1
        feedback = np.concatenate([position_error, rotation_error]) * self.gain
        return self.reference.twist(t) + feedback


def random_reference(
    workspace_low: np.ndarray,
    workspace_high: np.ndarray,
    rng: np.random.Generator,
    limits: RobotLimits | None = None,
    start_pose: np.ndarray | None = None,
    n_waypoints: int = 6,
    speed_factor_range: tuple[float, float] = (0.1, 2.0),
    overshoot: float = 0.0,
    max_angle: float = ROBOT_DATA_MAX_ANGLE,
) -> ReferenceTrajectory:
    """A random reference trajectory for recording robot data.

    Args:
        workspace_low, workspace_high: the task workspace corners (3,), m.
        rng: the random generator (seeded by the caller).
        limits: the robot's limits; segment speeds are drawn relative to them.
        start_pose: first waypoint (6,); a random pose if None.
        n_waypoints: waypoints after the start.
        speed_factor_range: each segment's mean speed is ``factor * limit`` with ``factor``
            drawn uniformly in this range (default 0.1x to 2x: slow to beyond the limits).
        overshoot: waypoints are drawn in the workspace grown by this much (m); the
            default 0 keeps the robot data inside the task workspace, as in the paper.
        max_angle: roll, pitch and yaw are drawn uniformly in ``[-max_angle, max_angle]``.
    """
    limits = limits if limits is not None else RobotLimits()
    low = np.asarray(workspace_low, dtype=float) - overshoot
    high = np.asarray(workspace_high, dtype=float) + overshoot
    low[2] = max(low[2], float(workspace_low[2]))

    def draw_pose() -> np.ndarray:
        return np.concatenate([rng.uniform(low, high), rng.uniform(-max_angle, max_angle, 3)])

    first = np.asarray(start_pose, dtype=float) if start_pose is not None else draw_pose()
    waypoints = np.array([first] + [draw_pose() for _ in range(n_waypoints)])
    # Uniform factors: the robot spends time ~1/factor in a segment, so about half the time
    # is below half the limit and a tenth beyond 1.5x (log-uniform factors leave ~2% there).
    factors = rng.uniform(*speed_factor_range, n_waypoints)
    steps = np.diff(waypoints, axis=0)
    distance = np.linalg.norm(steps[:, :3], axis=1)
    rotation = np.abs(wrap_angle(steps[:, 3:])).max(axis=1)
    durations = np.maximum(
        distance / (factors * limits.max_linear_speed),
        rotation / (factors * limits.max_angular_speed),
    )
    durations = np.maximum(durations, 0.1)
    # PCHIP: with segment durations that differ by 20x, a cubic spline would overshoot wildly.
    return ReferenceTrajectory(np.concatenate([[0.0], np.cumsum(durations)]), waypoints, "pchip")
