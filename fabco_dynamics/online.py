"""Online feasibility: one pose at a time, as a motion-capture stream delivers them.

The feasibility of step t needs ``p_{t+1}``, so each new pose yields the feasibility and the
haptic PWM value of the *previous* step; that is the one-step (50 ms at 20 Hz) latency of
the feedback. :meth:`OnlineFeasibility.finish` scores the last step, with the demonstrator
at rest after it — exactly what :meth:`DynamicsModels.feasibility` gives offline. With the
``"kinematic"`` estimator (the v1 arm) each pose is also followed by the arm's IK as it
arrives (:class:`fabco_feasibility.arm_kinematics.ArmFollower`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fabco_dynamics.models import DynamicsModels
from fabco_feasibility.arm_kinematics import DEFAULT_SIGMA_REACH_ARM, ArmFollower
from fabco_feasibility.scores import DEFAULT_TAU, check_finite_poses, haptic_pwm


@dataclass(frozen=True)
class StepFeasibility:
    """Feasibility of one step: its index, f_t, f_{t,d} (6,), the IDM action (6,) and the
    haptic PWM duty s_PWM in [0, 1]."""

    step: int
    f_t: float
    f_td: np.ndarray
    action: np.ndarray
    pwm: float


class OnlineFeasibility:
    """Streaming estimator over :class:`DynamicsModels`; call :meth:`reset` per demonstration.

    Args:
        models: the trained dynamics models.
        tau: haptic threshold (the handle vibrates with ``1 - f_t`` when ``1 - f_t >= tau``).
    """

    def __init__(self, models: DynamicsModels, tau: float = DEFAULT_TAU) -> None:
        haptic_pwm(np.ones(1), tau)  # validates tau
        self.models = models
        self.tau = tau
        self._follower = (
            None
            if models.kinematics is None
            else ArmFollower(
                models.kinematics, models.dt, models.sigma_limit, DEFAULT_SIGMA_REACH_ARM
            )
        )
        self.reset()

    def reset(self) -> None:
        """Forget the poses of the previous demonstration."""
        self._prev: np.ndarray | None = None
        self._cur: np.ndarray | None = None
        self._older: list[np.ndarray] = []
        self._step = 0
        if self._follower is not None:
            self._follower.reset()

    def _score(
        self, prev: np.ndarray, cur: np.ndarray, nxt: np.ndarray, last: bool = False
    ) -> StepFeasibility:
        # The poses before p_{t-1} an IDM with more context sees (at rest before the first).
        k = self.models.idm_past - 1
        older = ([self._older[0]] * k + self._older)[-k:] if self._older else [prev] * k
        history = np.array(older[-k:]).reshape(1, k, 6) if k else None
        arm = None if self._follower is None else self._follower.step_penalty(last)[None]
        result = self.models.transition_feasibility(prev[None], cur[None], nxt[None], history, arm)
        f_t = float(result.f_t[0])
        step = StepFeasibility(
            self._step, f_t, result.f_td[0], result.actions[0], float(haptic_pwm(f_t, self.tau))
        )
        self._step += 1
        return step

    def update(self, pose: np.ndarray) -> StepFeasibility | None:
        """Take the next pose (6,) (m, rad); return the previous step's feasibility, or None
        for the first pose of a demonstration. Raises ``ValueError`` on NaN/inf."""
        pose = check_finite_poses(pose, "pose")
        if pose.ndim != 1:
            raise ValueError(f"pose: expected one pose (6,), got shape {pose.shape}")
        if self._follower is not None:
            self._follower.push(pose)
        if self._cur is None:
            self._cur = pose
            return None
        prev = self._cur if self._prev is None else self._prev
        result = self._score(prev, self._cur, pose)
        if self._prev is not None:
            self._older = [*self._older, self._prev][-max(self.models.idm_past - 1, 1) :]
        self._prev, self._cur = self._cur, pose
        return result

    def finish(self) -> StepFeasibility | None:
        """Score the last pose's step (the demonstrator at rest afterwards); None if no pose
        came in. Call :meth:`reset` before the next demonstration."""
        if self._cur is None:
            return None
        prev = self._cur if self._prev is None else self._prev
        result = self._score(prev, self._cur, self._cur, last=True)
        self._prev = self._cur = None
        self._older = []
        return result
