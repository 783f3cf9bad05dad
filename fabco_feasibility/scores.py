"""Feasibility estimation and feasibility-aware weights (pure numpy).

Equation references are to the FABCO paper (Takahashi, Sasaki and Matsubara; sections
"Feasibility estimation", "Multimodal feasibility feedback", "Feasibility-aware policy
learning"). A pose is ``[x, y, z, roll, pitch, yaw]`` in metres and radians; every angle
difference is wrapped to (-pi, pi].

Nothing here knows about the dynamics models: callers compute the FDM's replayed next pose
``p~_{t+1} = f_FDM(p_t, f_IDM(p_{t-1}, p_t, p_{t+1}))`` and pass it in.
"""

from __future__ import annotations

import operator
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fabco_envs.robot import wrap_angle

__all__ = [
    "DEFAULT_AGGREGATION",
    "check_positive_int",
    "DEFAULT_GAMMA",
    "DEFAULT_KAPPA",
    "DEFAULT_TAU",
    "POSE_DIM",
    "SIGMA_ERROR_FLOOR",
    "Aggregation",
    "calibrate_sigma_f",
    "check_finite_poses",
    "episode_weight",
    "haptic_pwm",
    "longest_zero_run",
    "overall_feasibility",
    "pose_difference",
    "pose_feasibility",
    "step_weights",
    "training_weights",
    "wrap_angle",
]

Aggregation = Literal["min", "mean"]

POSE_DIM = 6
"""Pose components: x, y, z (m), roll, pitch, yaw (rad)."""
DEFAULT_TAU = 0.7
"""Haptic threshold tau (paper, Experimental settings)."""
DEFAULT_KAPPA = 0.7
"""Step-wise threshold kappa (paper, Learning)."""
DEFAULT_GAMMA = 10
"""Episode-wise threshold gamma, in steps (paper, Learning)."""
DEFAULT_AGGREGATION: Aggregation = "min"
"""Default overall feasibility: the minimum over components (``docs/estimator.md``).

With the paper's mean, one failing axis lowers f_t by at most 1/6, so tau = kappa = 0.7 would
only fire when about five components fail together; the minimum catches any single axis.
"""
SIGMA_ERROR_FLOOR = 1e-6
"""Smallest error quantile (m or rad) used by :func:`calibrate_sigma_f`.

A component whose held-out errors are all (near) zero would otherwise get sigma_f = 0, which
:func:`pose_feasibility` rejects. 1 um / 1 urad is far below motion-capture noise, so such a
component stays strict: any measurable error on it scores low.
"""

_MAX_REPORTED_FRAMES = 5


def pose_difference(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Pose difference ``a - b``, shape (..., 6) (broadcast).

    Position components (m) are plain differences; angle components (rad) are wrapped to
    (-pi, pi], so an angle error of 2*pi - 0.01 counts as -0.01.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    for name, arr in (("a", a), ("b", b)):
        if arr.ndim == 0 or arr.shape[-1] != POSE_DIM:
            raise ValueError(f"{name}: expected shape (..., {POSE_DIM}), got {arr.shape}")
    diff = a - b
    angles = diff[..., 3:]
    if angles.size and np.abs(angles).max() >= np.pi:  # differences within (-pi, pi) stay
        diff[..., 3:] = wrap_angle(angles)
    return diff


def check_finite_poses(poses: ArrayLike, name: str = "poses") -> NDArray[np.float64]:
    """Check a pose sequence (T, 6) or a single pose (6,); return it as float64.

    Raises ValueError if the shape is wrong, or naming the first few frame indices that hold
    NaN or inf (a single pose is frame 0). ``name`` labels the array in the message.
    """
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != POSE_DIM:
        raise ValueError(
            f"{name}: expected shape (T, {POSE_DIM}) or ({POSE_DIM},), got {arr.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(arr.reshape(-1, POSE_DIM)).all(axis=1))
    if bad.size:
        shown = ", ".join(str(i) for i in bad[:_MAX_REPORTED_FRAMES])
        more = ", ..." if bad.size > _MAX_REPORTED_FRAMES else ""
        raise ValueError(
            f"{name}: {bad.size} frame(s) hold NaN or inf, at frame indices [{shown}{more}]"
        )
    return arr


def _check_sigma_f(sigma_f: ArrayLike) -> NDArray[np.float64]:
    sigma = np.asarray(sigma_f, dtype=np.float64)
    if sigma.shape not in ((), (POSE_DIM,)):
        raise ValueError(f"sigma_f must be a scalar or shape ({POSE_DIM},), got {sigma.shape}")
    if not np.all(np.isfinite(sigma)) or np.any(sigma <= 0.0):
        raise ValueError(f"sigma_f must be finite and > 0, got {sigma_f!r}")
    return sigma


def _check_unit_interval(value: float, name: str) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:  # also rejects NaN
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return value


def _as_feasibility(f_t: ArrayLike, name: str = "f_t") -> NDArray[np.float64]:
    arr = np.asarray(f_t, dtype=np.float64)
    if not np.all((arr >= 0.0) & (arr <= 1.0)):  # also rejects NaN
        raise ValueError(f"{name}: feasibility values must be finite and in [0, 1]")
    return arr


def pose_feasibility(
    predicted_next: ArrayLike, observed_next: ArrayLike, sigma_f: ArrayLike
) -> NDArray[np.float64]:
    """Pose-level feasibility, paper Eq. (feasibility:pose-level).

    ``f_{t,d} = exp(-|p~_{t+1,d} - p_{t+1,d}| / sigma_f)``

    Args:
        predicted_next: FDM-replayed next poses p~_{t+1}, shape (T, 6) or (6,).
        observed_next: demonstrated next poses p_{t+1}, same shape.
        sigma_f: scale, a scalar (the paper) or one value per component (6,), in the
            component's unit (m for x, y, z; rad for roll, pitch, yaw); all entries > 0.
            Use :func:`calibrate_sigma_f` to choose it from held-out robot data.

    Returns:
        f_{t,d} in [0, 1], same shape as the inputs; angle errors are wrapped first.
    """
    sigma = _check_sigma_f(sigma_f)
    predicted = check_finite_poses(predicted_next, "predicted_next")
    observed = check_finite_poses(observed_next, "observed_next")
    if predicted.shape != observed.shape:
        raise ValueError(
            f"predicted_next {predicted.shape} and observed_next {observed.shape} differ in shape"
        )
    return np.exp(-np.abs(pose_difference(predicted, observed)) / sigma)


def overall_feasibility(
    f_td: ArrayLike, aggregation: Aggregation = DEFAULT_AGGREGATION
) -> NDArray[np.float64]:
    """Overall feasibility f_t from pose-level f_{t,d}, shape (T, 6) -> (T,) (or (6,) -> ()).

    ``"mean"``: paper Eq. (feasibility:overall), ``f_t = 1/6 sum_d f_{t,d}``.
    ``"min"`` (default): ``f_t = min_d f_{t,d}``, so one infeasible axis is enough to flag
    the step (see :data:`DEFAULT_AGGREGATION`).
    """
    if aggregation not in ("min", "mean"):
        raise ValueError(f"aggregation must be 'min' or 'mean', got {aggregation!r}")
    f = _as_feasibility(f_td, "f_td")
    if f.ndim == 0 or f.shape[-1] != POSE_DIM:
        raise ValueError(f"f_td: expected shape (..., {POSE_DIM}), got {f.shape}")
    return f.min(axis=-1) if aggregation == "min" else f.mean(axis=-1)


def haptic_pwm(f_t: ArrayLike, tau: float = DEFAULT_TAU) -> NDArray[np.float64]:
    """Haptic PWM duty cycle, paper Eq. (multimodal feedback), same shape as ``f_t``.

    ``s_PWM = 0 if 1 - f_t < tau else 1 - f_t``; tau in [0, 1]. The duty cycle is in [0, 1]
    (0: no vibration); :func:`fabco_demonstrators.haptics.pwm_to_byte` gives an 8-bit
    device's byte.
    """
    tau = _check_unit_interval(tau, "tau")
    infeasibility = 1.0 - _as_feasibility(f_t)
    return np.where(infeasibility < tau, 0.0, infeasibility)


def step_weights(f_t: ArrayLike, kappa: float = DEFAULT_KAPPA) -> NDArray[np.float64]:
    """Step-wise evaluation e_t^step = 1 if f_t >= kappa else 0 (paper, FPL), float {0., 1.}.

    Same shape as ``f_t``; kappa in [0, 1].
    """
    kappa = _check_unit_interval(kappa, "kappa")
    return (_as_feasibility(f_t) >= kappa).astype(np.float64)


def _as_step_evaluation(e: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(e, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"e: expected a 1-D step evaluation (T,), got shape {arr.shape}")
    if not np.all((arr == 0.0) | (arr == 1.0)):
        raise ValueError("e: step evaluations must be 0 or 1 (use step_weights on f_t first)")
    return arr


def longest_zero_run(e: ArrayLike) -> int:
    """f_MaxRun: the length of the longest run of consecutive zeros in e (T,) of {0, 1}.

    0 for an empty sequence or one with no zeros.
    """
    zero = (_as_step_evaluation(e) == 0.0).astype(np.int8)
    edges = np.diff(np.concatenate(([0], zero, [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return int((ends - starts).max()) if starts.size else 0


def check_positive_int(value: int, name: str) -> int:
    """``value`` as an int if it is an integer >= 1 (not a bool or float), else a
    ``ValueError`` naming ``name``."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    try:
        as_int = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}") from None
    if as_int < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return as_int


def _check_gamma(gamma: int) -> int:
    return check_positive_int(gamma, "gamma")


def episode_weight(e: ArrayLike, gamma: int = DEFAULT_GAMMA) -> float:
    """Episode-wise evaluation (paper, FPL): 0.0 if f_MaxRun(e) >= gamma else 1.0.

    ``e``: step evaluations (T,) in {0, 1}; ``gamma``: integer >= 1, in steps.
    An empty episode (T = 0) gets 0.0: it holds nothing to learn from, and counting it as
    accepted would inflate the number of usable episodes.
    """
    gamma = _check_gamma(gamma)
    e = _as_step_evaluation(e)
    if e.size == 0:
        return 0.0
    return 0.0 if longest_zero_run(e) >= gamma else 1.0


def training_weights(
    f_t: ArrayLike, kappa: float = DEFAULT_KAPPA, gamma: int = DEFAULT_GAMMA
) -> NDArray[np.float64]:
    """Per-step training weights w_t = e^episode * e_t^step (paper, FPL), (T,) -> (T,).

    ``f_t``: overall feasibility of one episode, (T,) in [0, 1]. An empty episode gives an
    empty array.
    """
    f = _as_feasibility(f_t)
    if f.ndim != 1:
        raise ValueError(f"f_t: expected one episode, shape (T,), got {f.shape}")
    e = step_weights(f, kappa)
    return episode_weight(e, gamma) * e


def calibrate_sigma_f(
    errors: ArrayLike, target: float = 0.9, quantile: float = 0.9
) -> NDArray[np.float64]:
    """Per-component sigma_f (6,) from held-out feasible robot transitions.

    ``errors``: per-component FDM errors |p~_{t+1,d} - p_{t+1,d}|, shape (N, 6), m and rad
    (angle errors already wrapped, e.g. via :func:`pose_difference`; signs are ignored).
    For each component d, with q_d the ``quantile``-th error, ``sigma_d = q_d / (-ln target)``,
    so a transition at that error scores exactly ``target`` in :func:`pose_feasibility`.
    q_d is floored at :data:`SIGMA_ERROR_FLOOR` so that sigma_f stays > 0.

    ``target`` in (0, 1), ``quantile`` in [0, 1].
    """
    target = float(target)
    if not 0.0 < target < 1.0:
        raise ValueError(f"target must be in (0, 1), got {target!r}")
    quantile = _check_unit_interval(quantile, "quantile")
    err = np.abs(np.asarray(errors, dtype=np.float64))
    if err.ndim != 2 or err.shape[1] != POSE_DIM or err.shape[0] == 0:
        raise ValueError(f"errors: expected shape (N, {POSE_DIM}) with N >= 1, got {err.shape}")
    if not np.all(np.isfinite(err)):
        raise ValueError("errors: hold NaN or inf")
    q = np.maximum(np.quantile(err, quantile, axis=0), SIGMA_ERROR_FLOOR)
    return q / -np.log(target)
