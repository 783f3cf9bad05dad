"""Simulated demonstrators: stand-ins for the paper's human subjects.

A :class:`SimulatedDemonstrator` produces the poses ``[x, y, z, roll, pitch, yaw]`` (m, rad) of
the hand-held peg tip, one per ``1 / fps`` (20 Hz by default), for the task envs in
``mode="demonstration"``. Its behaviour comes from a subject's :class:`SubjectParams`, drawn
from the documented distributions in :data:`SUBJECT_PRIORS`, which are set a priori and not
tuned to policy results.

Session protocol (what a session runner does per demonstration)::

    demonstrator = SimulatedDemonstrator("peg", subject=3, seed=0)
    pose = demonstrator.begin(demo_index)        # first pose: reset the env there,
    env.reset(options={"initial_pose": pose})    # e.g. as the initial pose
    pwm = 0.0
    while (pose := demonstrator.next_pose(pwm)) is not None:
        obs, _, terminated, truncated, info = env.step(pose)
        pwm = ...  # online feasibility -> haptic PWM duty in [0, 1] (0 without haptics)
        if terminated or truncated:
            break
    demonstrator.review(poses, f_t, f_td)        # visual feedback, if the condition has it

Motion model
------------
Positions follow minimum-jerk (5th-order) time scalings between via points; a phase time
``tau`` advances by ``rate * dt`` per frame, so slowing down (``rate < 1``) stretches the
motion without changing its path. On top of the planned path: physiological tremor (a
sinusoid of ``tremor_amplitude`` at ``tremor_frequency``, own phase per axis), slow drift
(smooth second-order Gauss-Markov noise per axis, :class:`_SmoothNoise`, faded out where the
hand is guided precisely: in the vials, at the via points, and vertically while the tip
slides on the table), and orientation wobble (the same noise on roll, pitch and yaw, 1 s
time constant).

- Peg insertion: rest in the right vial (tip at z = 0.02 m); lift straight up to
  ``lift_height``; pause; transport to above the left vial along an arc whose apex (over
  the wall) is at the demo's clearance and whose lateral swing ``lateral * sin(pi s)`` peaks
  there; pause; align over the bore (xy within 1 mm of its axis); insert to z 0.015-0.025 m;
  hold still :data:`HOLD_FRAMES` frames; finished. The transport duration makes the peak tip
  speed along the arc equal to the demo's speed.
- Circle tracing: from the start point (10 mm above the circle at angle 0), touch down on
  the table while speeding up, trace five laps plus a little at the demo's speed on a
  slightly offset, elliptic circle, then slow down while lifting off.

Two subject models (``model=``, :data:`SUBJECT_MODELS`)
-------------------------------------------------------
``feedback`` (the default) acts only on what the feedback shows; ``oracle`` reads the robot's
limits, a reference to compare it with. Both share the motion model above; the
feedback model adds two mechanisms to it:

- speed varies within a demonstration: the phase rate is multiplied by ``1 + n(t)``, ``n``
  smooth noise of sd ``speed_fluctuation`` and time constant :data:`FLUCTUATION_TIME`;
- signal-dependent motor noise: smooth path noise (time constant :data:`MOTOR_NOISE_TIME`)
  whose sd is ``motor_noise`` times the hand's current planned speed (m per m/s), faded
  like the drift.

Its response to feedback:

- Haptic: the vibration ``u`` (felt after ``reaction_delay``) carries no direction. When it
  starts the subject tries the first correction of its :attr:`~SimulatedDemonstrator.
  search_order` (:data:`CORRECTIONS`: slow down, lower the arc toward the wall's top
  ``MIN_APEX``, pull the swing in; circle: slow down, or trace more steadily, which changes
  no speed), made at the oracle's rates times a noisy gain ``1 + adaptation_noise N(0, 1)``,
  for ``probe_time``. It keeps the correction if the vibration stopped or fell by
  :data:`VIBRATION_JND` of its intensity at the start (that correction is then tried first
  from now on); otherwise it undoes it (at most :data:`MAX_CORRECTION_SPEED`; the pace
  recovers with ``recovery_time``) and tries the next one. Between demonstrations it keeps
  ``haptic_memory`` of the kept corrections, as the oracle does.
- Visual (``review``): it sees where the path is red (``f_t <`` :data:`FEASIBLE`) and which
  position component's ``f_{t,d}`` is weakest on the red steps, never the speeds, the limit
  or the workspace. Peg: red where the path is highest (top :data:`EXTREME_SHARE` of its
  own height range) with z weakest reads "too high" (lower the arc), red where it swings
  widest with y weakest reads "too wide" (pull in), anything else "too fast"; circle: red
  reads "too fast". With probability ``wrong_choice`` it picks another correction instead.
  One correction of ``correction_step`` (times ``1 + adaptation_noise N(0, 1)``) per review:
  speed x (1 - step), the arc's rise over ``MIN_APEX`` x (1 - step), the swing x (1 - step).

The oracle model's response to feedback:

- Haptic (online, ``next_pose(haptic)``): the subject feels the PWM duty ``u`` after
  ``reaction_delay``. The rate obeys ``d rate/dt = -haptic_slowing * u * rate +
  (1 - rate) / recovery_time`` (at least :data:`RATE_MIN`). In the peg task vibration also
  lowers the arc's apex toward ``safe_clearance`` (at ``haptic_correction * u`` per second
  of the remaining gap) and pulls the lateral swing in toward y = 0 (its scale decays at
  ``haptic_correction * u`` per second), both at most :data:`MAX_CORRECTION_SPEED`; the
  correction is kept for the rest of the demonstration. After a demonstration with
  vibration the subject keeps ``haptic_memory`` of it: the preferred speed drops by that
  fraction of the strongest slowing, the preferred clearance moves that fraction of the way
  to ``margin`` below the corrected apex, the lateral swing shrinks likewise.
- Visual (``review``): steps with ``f_t <`` :data:`FEASIBLE` are "red". Red steps above the
  workspace top lower the preferred clearance toward ``margin`` below the top; red steps
  beyond the workspace's side shrink the lateral swing toward ``margin`` inside the side;
  red steps faster than the robot's speed limit slow the preferred speed toward
  ``(1 - speed_margin)`` times the speed that would have kept them within the limit (90th
  percentile of their speeds). A red step that none of these explains is read from the
  pose-level view: its weakest position component picks height (z), width (y) or speed (x).
  Each change moves ``learning_rate`` of the way, times ``1 + adaptation_noise * N(0, 1)``.
- A demonstration with neither vibration nor red steps lets the preferred speed return
  ``pace_return`` of the way to the subject's natural ``speed`` (people drift back to their
  own pace when nothing tells them otherwise). Feedback never slows the preferred speed
  below :data:`MIN_SPEED_FRACTION` of the natural speed.

Without feedback nothing moves the preferences; only ``practice_speedup`` makes later
demonstrations slightly faster, away from feasibility. :meth:`SimulatedDemonstrator.begin`
closes the previous demonstration (haptic memory, pace return) before planning the next.

The improvement panel of the feedback figure (the session's mean f_t so far and the change)
is not modelled: the simulated subjects ignore it and react only to the red steps and the
vibration. ``begin(demo_index, start)`` starts a demonstration at a requested pose (a
suggested start): the subject moves calmly from there into its usual motion.

Randomness: subject parameters from ``SeedSequence([subject, seed_code])`` (the task
spec's ``seed_code``; other populations: :meth:`SubjectParams.draw`); the feedback model's
first search order from ``SeedSequence([subject, seed_code, SEARCH_TAG, population])``;
everything per demonstration (variability, tremor phases, drift,
wobble, adaptation noise) from ``SeedSequence([subject, seed_code, MOTION_TAG, seed,
demo_index])``, so the same ``(task, subject, seed)`` and the same calls give the same poses
bit for bit, and a demo's draws do not depend on how long earlier demos ran.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from fabco_demonstrators.motion_plans import (
    MIN_APEX,
    PLANS,
    TREMOR_FREQUENCY_SD,
    WOBBLE_TIME,
    _CirclePlan,
    _PegPlan,
    _SmoothNoise,
)
from fabco_demonstrators.subjects import (
    CIRCLE,
    PEG,
    SubjectParams,
    _check_index,
    subjects_spec,
)
from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import TaskSpec

MOTION_TAG = 0x6D6F74
"""Third seed word of the per-demonstration generators (keeps them apart from the draws)."""

FEASIBLE = 0.7
"""Steps with f_t below this are what the subject notices in the visual review."""
SPEED_LIMIT = RobotLimits().max_linear_speed
"""The linear speed (m/s) subjects learn to stay under from the visual review."""
RATE_MIN = 0.35
"""Haptic slowing never brings the time-scaling rate below this."""
MAX_CORRECTION_SPEED = 0.1
"""Haptic corrections of height and lateral swing move the hand at most this fast (m/s)."""
HOLD_FRAMES = 4
"""Frames the hand holds still at the end (peg inserted; circle lifted off)."""
PRACTICE_DEMOS = 8.0
"""Time constant (demonstrations) of the practice speed-up."""
MIN_SPEED_FRACTION = 0.5
"""Feedback never slows a preferred speed below this fraction of the natural speed."""


# The feedback model (docs/study.md, "What the simulated subjects know").
SUBJECT_MODELS = ("feedback", "oracle")
"""``feedback``: acts only on what the feedback shows; ``oracle``: a reference model whose
review reads the robot's speed limit and workspace and whose vibration triggers every right
correction at once (to compare with)."""
DEFAULT_MODEL = "feedback"
CORRECTIONS = {PEG: ("slow", "lower", "in"), CIRCLE: ("slow", "steady")}
"""What a subject can change, per task: slow down, lower the arc over the wall, pull the
lateral swing in; "steady" (circle) is tracing more carefully, which changes no speed."""
SEARCH_TAG = 0x736561
"""Third seed word of a subject's first order of trying corrections under vibration."""
FLUCTUATION_TIME = 1.0
"""Time constant (s) of the speed fluctuation within a demonstration."""
MOTOR_NOISE_TIME = 0.2
"""Time constant (s) of the signal-dependent path noise."""
VIBRATION_JND = 0.2
"""Relative drop of the vibration intensity a subject notices (a Weber fraction)."""
EXTREME_SHARE = 0.25
"""A review reads red steps in this top share of the path's range (height, or lateral
distance from the start) as "the path is red where it is highest / widest"."""


@dataclass
class _Trial:
    """One correction a subject tries under vibration: which, the felt intensity when it
    began, its noisy gain, and the corrected value before it (to undo it)."""

    correction: str
    before: float
    gain: float
    start_value: float
    elapsed: float = 0.0


def _toward(value: float, target: float, step: float) -> float:
    """``value`` moved toward ``target`` by at most ``step``."""
    return value + max(min(target - value, step), -step)


def _extreme(values: np.ndarray) -> np.ndarray:
    """Steps (bool (T,)) in the top :data:`EXTREME_SHARE` of ``values``' range."""
    low, high = float(values.min()), float(values.max())
    return values >= high - EXTREME_SHARE * (high - low)


class SimulatedDemonstrator:
    """A simulated subject demonstrating one task, with its response to feedback.

    Args:
        task: the task's spec, short name or env id (one with simulated subjects,
            :func:`fabco_demonstrators.subjects.subjects_spec`).
        subject: subject number (>= 0); draws :class:`SubjectParams` unless ``params``.
        params: the subject's parameters, to override the draw.
        seed: seed (>= 0) of the per-demonstration randomness; None means 0.
        fps: pose rate (Hz); ``next_pose`` is called once per ``1 / fps``.
        population: the population the subject is drawn from (:meth:`SubjectParams.draw`).
        model: ``"feedback"`` (acts only on what the feedback shows) or ``"oracle"`` (the
            reference model, which reads the robot's limit and workspace); see
            :data:`SUBJECT_MODELS`.
    """

    def __init__(
        self,
        task: TaskSpec | str,
        subject: int,
        params: SubjectParams | None = None,
        seed: int | None = None,
        fps: float = 20.0,
        population: int = 0,
        model: str = DEFAULT_MODEL,
    ) -> None:
        subjects = subjects_spec(task)
        self.task = subjects.name
        _check_index(subject, "subject")
        seed = 0 if seed is None else seed
        _check_index(seed, "seed")
        if not math.isfinite(fps) or fps <= 0:
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        if model not in SUBJECT_MODELS:
            raise ValueError(f"subject model must be one of {SUBJECT_MODELS}, got {model!r}")
        self.subject = int(subject)
        self.seed = int(seed)
        self.fps = float(fps)
        self.dt = 1.0 / self.fps
        self.model = model
        self.params = (
            params if params is not None else SubjectParams.draw(subjects, subject, population)
        )
        self._seed_code = subjects.seed_code
        self._workspace = subjects.workspace
        self._speed = self.params.speed
        self._clearance = self.params.clearance
        self._lateral = self.params.lateral_offset
        self._plan: _PegPlan | _CirclePlan | None = None
        self._consolidated = True
        order = np.random.default_rng(
            np.random.SeedSequence([self.subject, self._seed_code, SEARCH_TAG, int(population)])
        ).permutation(len(CORRECTIONS[self.task]))
        self._order = [CORRECTIONS[self.task][i] for i in order]
        self.trials: list[tuple[str, bool]] = []
        """The feedback model's correction trials in the current demonstration under
        vibration, in order: (correction, kept)."""
        self.choices: list[str] = []
        """The feedback model's corrections picked in the visual reviews so far."""

    # ------------------------------------------------------------------ preferences
    @property
    def preferences(self) -> dict[str, float]:
        """The current (adapted) preferences: ``speed`` (m/s; peg: peak transport speed,
        circle: tracing speed), ``clearance`` and ``lateral_offset`` (m, peg)."""
        return {"speed": self._speed, "clearance": self._clearance, "lateral_offset": self._lateral}

    @property
    def pose_noise(self) -> float:
        """The std (m) of the position jitter in this subject's poses that no robot should
        follow: its tremor's rms per axis, ``tremor_amplitude / sqrt(2)`` (the simulated
        capture adds none), for the estimator's calibration
        (:meth:`fabco_dynamics.models.DynamicsModels.at_pose_noise`)."""
        return self.params.tremor_amplitude / math.sqrt(2.0)

    @property
    def search_order(self) -> list[str]:
        """The feedback model's corrections in the order it tries them under vibration (what
        stopped the vibration before comes first)."""
        return list(self._order)

    # ------------------------------------------------------------------ a demonstration
    def begin(self, demo_index: int, start: np.ndarray | None = None) -> np.ndarray:
        """Plan demonstration ``demo_index`` (>= 0) from the current preferences plus
        demo-to-demo variability; return its first pose (6,) (m, rad).

        ``start``: a pose (6,) (m, rad) to start at (a suggested start); the subject moves
        calmly (:data:`APPROACH_SPEED`) from its position into the usual motion (peg: to the
        via point above the right vial; circle: to the usual start point). None: the usual
        start. The same draws are made either way.
        """
        _check_index(demo_index, "demo_index")
        p = self.params
        if self._plan is not None:
            self._consolidate()
            if not (self._vibrated or self._red):
                self._speed += p.pace_return * (p.speed - self._speed)
        sequence = np.random.SeedSequence(
            [self.subject, self._seed_code, MOTION_TAG, self.seed, int(demo_index)]
        )
        motion, review = sequence.spawn(2)
        rng = np.random.default_rng(motion)
        self._rng = rng
        self._review_rng = np.random.default_rng(review)
        practice = 1.0 + p.practice_speedup * (1.0 - math.exp(-demo_index / PRACTICE_DEMOS))
        speed = self._speed * practice * math.exp(p.speed_variability * rng.normal())
        planned = replace(p, clearance=self._clearance, lateral_offset=self._lateral)
        self._plan = PLANS[self.task](planned, speed, rng)
        if start is not None:
            start = np.asarray(start, dtype=float)
            if start.shape != (6,) or not np.all(np.isfinite(start)):
                raise ValueError(f"start must be 6 finite numbers (m, rad), got {start!r}")
            self._plan.start_from(start[:3])
        self._tremor_frequency = p.tremor_frequency + TREMOR_FREQUENCY_SD * rng.normal()
        self._tremor_phase = rng.uniform(0.0, 2.0 * math.pi, 3)
        self._drift = _SmoothNoise(p.drift_std, p.drift_time, self.dt, 3, rng)
        self._wobble = _SmoothNoise(p.wobble_std, WOBBLE_TIME, self.dt, 3, rng)
        if self.model == "feedback":
            self._fluctuation = _SmoothNoise(p.speed_fluctuation, FLUCTUATION_TIME, self.dt, 1, rng)
            self._motor = _SmoothNoise(1.0, MOTOR_NOISE_TIME, self.dt, 3, rng)
        self._felt: deque[float] = deque([0.0] * round(p.reaction_delay * self.fps))
        self._tau = 0.0
        self._time = 0.0
        self._rate = 1.0
        self._min_rate = 1.0
        self._lowering = 0.0
        self._lateral_scale = 1.0
        self._trial: _Trial | None = None
        self._revert: dict[str, float] = {}
        self.trials = []
        self._vibrated = False
        self._red = False
        self._finished = False
        self._consolidated = False
        self._hand_speed = 0.0
        self._planned = self._plan.position(0.0, 0.0, 1.0)[0]
        return self._pose()

    def next_pose(self, haptic: float = 0.0) -> np.ndarray | None:
        """The next pose (6,) (m, rad), 1 / fps after the previous one, or None once the
        demonstration is finished.

        Args:
            haptic: PWM duty in [0, 1] the handle vibrates with now (0: no vibration).
        """
        if self._plan is None:
            raise RuntimeError("call begin() before next_pose()")
        haptic = float(haptic)
        if not 0.0 <= haptic <= 1.0:
            raise ValueError(f"haptic must be a PWM duty in [0, 1], got {haptic!r}")
        if self._finished:
            return None
        p, dt = self.params, self.dt
        self._felt.append(haptic)
        u = self._felt.popleft()
        if self.model == "oracle":
            self._rate += dt * (
                -p.haptic_slowing * u * self._rate + (1.0 - self._rate) / p.recovery_time
            )
            self._rate = max(self._rate, RATE_MIN)
            self._min_rate = min(self._min_rate, self._rate)
            if u > 0.0:
                self._vibrated = True
                if isinstance(self._plan, _PegPlan):
                    self._correct_peg(u)
            self._tau += self._rate * dt
        else:
            self._search(u)
            self._fluctuation.step(self._rng)
            self._tau += self._rate * max(1.0 + float(self._fluctuation.value[0]), 0.0) * dt
        self._time += dt
        self._drift.step(self._rng)
        self._wobble.step(self._rng)
        if self.model == "feedback":
            self._motor.step(self._rng)
        if self._tau > self._plan.end + HOLD_FRAMES * dt:
            self._finished = True
            return None
        return self._pose()

    def _correct_peg(self, u: float) -> None:
        """Oracle model: lower the apex and pull the lateral swing in while vibration ``u``
        is felt."""
        plan, p, dt = self._plan, self.params, self.dt
        assert isinstance(plan, _PegPlan)
        gap = max(plan.clearance - p.safe_clearance - self._lowering, 0.0)
        self._lowering += dt * min(p.haptic_correction * u * gap, MAX_CORRECTION_SPEED)
        shrink = p.haptic_correction * u * self._lateral_scale
        if plan.lateral != 0.0:
            shrink = min(shrink, MAX_CORRECTION_SPEED / abs(plan.lateral))
        self._lateral_scale = max(self._lateral_scale - dt * shrink, 0.0)

    # ------------------------------------------------------------------ the feedback model
    def _search(self, u: float) -> None:
        """Feedback model, one frame with felt vibration ``u``: judge the running trial (keep
        its correction if the vibration dropped by :data:`VIBRATION_JND` or stopped, undo it
        otherwise), start the next one while it vibrates, and apply the corrections."""
        p, dt = self.params, self.dt
        trial = self._trial
        if trial is not None:
            trial.elapsed += dt
            if u == 0.0 or trial.elapsed >= p.probe_time:
                kept = u <= (1.0 - VIBRATION_JND) * trial.before
                self.trials.append((trial.correction, kept))
                self._order.remove(trial.correction)
                if kept:
                    self._order.insert(0, trial.correction)
                    if trial.correction == "slow":
                        self._min_rate = min(self._min_rate, self._rate)
                else:
                    self._order.append(trial.correction)
                    self._revert[trial.correction] = trial.start_value
                self._trial = trial = None
        if u > 0.0:
            self._vibrated = True
            if trial is None:
                correction = self._order[0]
                self._revert.pop(correction, None)
                gain = max(1.0 + p.adaptation_noise * self._rng.normal(), 0.0)
                start = {"slow": 1.0, "lower": self._lowering, "in": self._lateral_scale}
                self._trial = trial = _Trial(correction, u, gain, start.get(correction, 0.0))
        slowing = 0.0
        if trial is not None and trial.correction == "slow":
            slowing = p.haptic_slowing * u * trial.gain
        self._rate += dt * (-slowing * self._rate + (1.0 - self._rate) / p.recovery_time)
        self._rate = max(self._rate, RATE_MIN)
        plan = self._plan
        if not isinstance(plan, _PegPlan):
            return
        lateral_speed = MAX_CORRECTION_SPEED / max(abs(plan.lateral), 1e-9)
        if trial is not None and trial.correction == "lower":
            gap = max(plan.clearance - MIN_APEX - self._lowering, 0.0)
            rate = p.haptic_correction * u * trial.gain * gap
            self._lowering += dt * min(rate, MAX_CORRECTION_SPEED)
        elif "lower" in self._revert:
            self._lowering = _toward(
                self._lowering, self._revert["lower"], MAX_CORRECTION_SPEED * dt
            )
        if trial is not None and trial.correction == "in":
            shrink = min(p.haptic_correction * u * trial.gain * self._lateral_scale, lateral_speed)
            self._lateral_scale = max(self._lateral_scale - dt * shrink, 0.0)
        elif "in" in self._revert:
            self._lateral_scale = _toward(
                self._lateral_scale, self._revert["in"], lateral_speed * dt
            )

    def _review_figure(self, poses: np.ndarray, red: np.ndarray, f_td: np.ndarray) -> None:
        """Feedback model's visual review: read the figure (where the path is red, which
        component's f_{t,d} is weakest there), pick one correction (a wrong one with
        ``wrong_choice``) and make it by ``correction_step`` (noisy)."""
        p, rng = self.params, self._review_rng
        weakest = int(np.bincount(np.argmin(f_td[red, :3], axis=1), minlength=3).argmax())
        candidates = CORRECTIONS[self.task]
        choice = "slow"
        if isinstance(self._plan, _PegPlan):
            if weakest == 2 and (red & _extreme(poses[:, 2])).any():
                choice = "lower"
            elif weakest == 1 and (red & _extreme(np.abs(poses[:, 1] - poses[0, 1]))).any():
                choice = "in"
        if rng.random() < p.wrong_choice:
            others = [c for c in candidates if c != choice]
            choice = others[int(rng.integers(len(others)))]
        self.choices.append(choice)
        step = min(p.correction_step * max(1.0 + p.adaptation_noise * rng.normal(), 0.0), 1.0)
        if choice == "slow":
            self._slow_to(self._speed * (1.0 - step))
        elif choice == "lower":
            self._clearance = max(self._clearance - step * (self._clearance - MIN_APEX), MIN_APEX)
        elif choice == "in":
            self._lateral *= 1.0 - step

    def _pose(self) -> np.ndarray:
        assert self._plan is not None
        position, weight = self._plan.position(self._tau, self._lowering, self._lateral_scale)
        phase = 2.0 * math.pi * self._tremor_frequency * self._time + self._tremor_phase
        tremor = self.params.tremor_amplitude * np.sin(phase)
        planned = position
        position = position + weight * self._drift.value + tremor
        if self.model == "feedback":
            # Signal-dependent noise: its sd grows with the hand's speed.
            self._hand_speed = float(np.linalg.norm(planned - self._planned)) / self.dt
            self._planned = planned
            noise = self.params.motor_noise * self._hand_speed * self._motor.value
            position = position + weight * noise
        if self._plan.on_table:
            position[2] = max(position[2], 0.0)  # the table stops the tip
        return np.concatenate([position, self._wobble.value])

    # ------------------------------------------------------------------ adaptation
    def _consolidate(self) -> None:
        """Keep ``haptic_memory`` of the last demonstration's haptic corrections (once)."""
        if self._consolidated:
            return
        self._consolidated = True
        if not self._vibrated:
            return
        p = self.params
        self._slow_to(self._speed * (1.0 - p.haptic_memory * (1.0 - self._min_rate)))
        if isinstance(self._plan, _PegPlan) and self._lowering > 0.0:
            target = self._plan.clearance - self._lowering - p.margin
            if target < self._clearance:
                self._clearance += p.haptic_memory * (target - self._clearance)
        self._lateral *= 1.0 - p.haptic_memory * (1.0 - self._lateral_scale)
        self._clearance = max(self._clearance, MIN_APEX)

    def _slow_to(self, speed: float) -> None:
        """Lower the preferred speed to ``speed`` (m/s), not below the floor."""
        self._speed = max(min(speed, self._speed), MIN_SPEED_FRACTION * self.params.speed)

    def review(self, poses: np.ndarray, f_t: np.ndarray, f_td: np.ndarray) -> None:
        """Visual feedback after a demonstration: adapt the preferences for the next one.

        Args:
            poses: the demonstrated poses (T, 6), m and rad, at ``fps``.
            f_t: overall feasibility per step (T,), in [0, 1].
            f_td: feasibility per step and pose component (T, 6), in [0, 1].
        """
        if self._plan is None:
            raise RuntimeError("call begin() and demonstrate before review()")
        poses, f_t, f_td = (np.asarray(a, dtype=float) for a in (poses, f_t, f_td))
        steps = len(poses)
        if poses.shape != (steps, 6) or f_t.shape != (steps,) or f_td.shape != (steps, 6):
            raise ValueError(
                "review needs poses (T, 6), f_t (T,) and f_td (T, 6) with the same T, got "
                f"{poses.shape}, {f_t.shape}, {f_td.shape}"
            )
        if steps == 0 or not all(np.all(np.isfinite(a)) for a in (poses, f_t, f_td)):
            raise ValueError("review needs at least one step and finite values")
        self._consolidate()
        p = self.params
        red = f_t < FEASIBLE
        if not red.any():
            return
        self._red = True
        if self.model == "feedback":
            self._review_figure(poses, red, f_td)
            return
        low, high = self._workspace
        speed = np.zeros(steps)
        speed[1:] = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) * self.fps
        too_high = poses[:, 2] > high[2]
        too_wide = np.any((poses[:, :2] < low[:2]) | (poses[:, :2] > high[:2]), axis=1)
        too_fast = speed > SPEED_LIMIT
        unexplained = ~(too_high | too_wide | too_fast)
        weakest = np.argmin(f_td[:, :3], axis=1)
        too_high |= unexplained & (weakest == 2)
        too_wide |= unexplained & (weakest == 1)
        too_fast |= unexplained & (weakest == 0)
        rng = self._review_rng

        def step(change: float) -> float:
            return p.learning_rate * change * max(1.0 + p.adaptation_noise * rng.normal(), 0.0)

        steerable = isinstance(self._plan, _PegPlan)
        if steerable and (red & too_high).any():
            target = high[2] - p.margin
            if target < self._clearance:
                self._clearance = max(self._clearance + step(target - self._clearance), MIN_APEX)
        if steerable and (red & too_wide).any():
            target = high[1] - p.margin  # the peg workspace is symmetric about y = 0
            if target < abs(self._lateral):
                self._lateral = math.copysign(
                    abs(self._lateral) + step(target - abs(self._lateral)), self._lateral
                )
        if (red & too_fast).any():
            observed = float(np.percentile(speed[red & too_fast], 90))
            ratio = min(1.0, SPEED_LIMIT / observed) if observed > 0 else 1.0
            target = self._speed * ratio * (1.0 - p.speed_margin)
            self._slow_to(self._speed + step(target - self._speed))
