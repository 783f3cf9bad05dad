"""Who a simulated subject is: the population priors and one subject's drawn parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from fabco_envs import circle_tracing, peg_insertion
from fabco_envs.tasks import TaskSpec, task_spec

PEG = peg_insertion.SPEC.name


CIRCLE = circle_tracing.SPEC.name


POPULATION_TAG = 0x706F70
"""Third seed word of the subject draws of populations other than 0."""


def subjects_spec(task: TaskSpec | str) -> TaskSpec:
    """The spec of the task whose simulated subjects demonstrate ``task`` (a spec, short name
    or env id): its own, or its ``subjects_of``'s; its name is ``"peg"`` or ``"circle"``.

    Raises:
        ValueError: an unknown task, or one that has no simulated subjects (a task of your
            own: use the scripted or replay demonstrators).
    """
    spec = task_spec(task)
    subjects = spec if spec.subjects_of is None else task_spec(spec.subjects_of)
    if subjects.name not in SUBJECT_PRIORS:
        raise ValueError(
            f"no simulated subjects for task {spec.name!r} ({spec.env_id}; they exist for "
            f"{sorted(SUBJECT_PRIORS)}); use the scripted or replay demonstrators"
        )
    return subjects


@dataclass(frozen=True)
class Prior:
    """A documented distribution of one subject parameter.

    ``kind``: ``"uniform"`` on ``[low, high]``; ``"normal"`` with mean ``a`` and sd ``b``,
    truncated to ``[low, high]`` (redrawn until inside); ``"lognormal"``: ``a * exp(N(0, b))``
    (median ``a``, log-sd ``b``), truncated likewise; ``"sign"``: -1 or +1 with equal odds.
    """

    kind: str
    low: float
    high: float
    unit: str
    models: str
    a: float = 0.0
    b: float = 0.0

    def draw(self, rng: np.random.Generator) -> float:
        """One value from the distribution."""
        if self.kind == "sign":
            return -1.0 if rng.random() < 0.5 else 1.0
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        while True:
            z = rng.standard_normal()
            x = self.a + self.b * z if self.kind == "normal" else self.a * math.exp(self.b * z)
            if self.low <= x <= self.high:
                return float(x)


def _uniform(low: float, high: float, unit: str, models: str) -> Prior:
    return Prior("uniform", low, high, unit, models)


_COMMON_PRIORS: dict[str, Prior] = {
    "speed_variability": _uniform(0.03, 0.08, "log-sd", "demo-to-demo spread of the speed"),
    "practice_speedup": _uniform(
        0.0, 0.08, "fraction", "speed x (1 + p (1 - exp(-demo / 8))): faster with practice"
    ),
    "tremor_amplitude": _uniform(0.0001, 0.0005, "m", "physiological tremor, per axis"),
    "tremor_frequency": _uniform(8.0, 12.0, "Hz", "physiological tremor frequency"),
    "drift_std": _uniform(0.001, 0.003, "m", "slow drift of the hand (stationary sd per axis)"),
    "drift_time": _uniform(0.5, 1.5, "s", "time constant of the drift"),
    "wobble_std": _uniform(0.005, 0.025, "rad", "orientation wobble (stationary sd per angle)"),
    "reaction_delay": _uniform(0.15, 0.40, "s", "delay from vibration to reaction"),
    "haptic_slowing": _uniform(
        1.5, 4.0, "1/s per unit PWM", "how fast vibration brings the time-scaling rate down"
    ),
    "recovery_time": _uniform(2.0, 6.0, "s", "time constant of speeding up again"),
    "haptic_memory": _uniform(
        0.3, 0.7, "fraction", "share of a demo's haptic corrections kept for the next demos"
    ),
    "learning_rate": _uniform(
        0.3, 0.8, "fraction", "oracle model: share of the visual correction adopted"
    ),
    "adaptation_noise": _uniform(
        0.05, 0.25, "relative sd", "noise on each adaptation step (x (1 + sd N(0, 1)))"
    ),
    "speed_margin": _uniform(
        0.05,
        0.15,
        "fraction",
        "oracle model: how far under the speed limit the subject aims after review",
    ),
    "pace_return": _uniform(
        0.02, 0.1, "fraction", "return toward the natural speed after a demo without feedback"
    ),
    "clearance": Prior(
        "normal",
        0.19,
        0.32,
        "m",
        "peg: preferred apex tip height over the wall (workspace top 0.23, wall 0.15)",
        a=0.255,
        b=0.025,
    ),
    "clearance_variability": _uniform(0.004, 0.012, "m", "peg: demo-to-demo sd of the apex"),
    "lateral_offset": _uniform(
        -0.22, 0.22, "m", "peg: lateral swing at the wall (|y| > 0.15 leaves the workspace)"
    ),
    "lateral_variability": _uniform(0.005, 0.015, "m", "peg: demo-to-demo sd of the lateral swing"),
    "lift_height": _uniform(0.08, 0.11, "m", "peg: tip height of the via points above the vials"),
    "precision_speed": _uniform(0.05, 0.10, "m/s", "peg: peak speed of aligning and inserting"),
    "placement_error": _uniform(
        0.002, 0.006, "m", "peg: sd of where the transport ends relative to the goal vial"
    ),
    "safe_clearance": _uniform(
        0.18, 0.21, "m", "peg, oracle model: apex height the subject lowers toward under vibration"
    ),
    "haptic_correction": _uniform(
        1.0, 3.0, "1/s per unit PWM", "peg: rate of lowering / pulling in under vibration"
    ),
    "margin": _uniform(
        0.005, 0.025, "m", "peg: distance inside the workspace the subject aims for after feedback"
    ),
    "radius_error": _uniform(0.001, 0.003, "m", "circle: demo-to-demo sd of the traced radius"),
    "ellipse": _uniform(
        0.01, 0.04, "fraction", "circle: largest relative ellipticity (per demo U(0, ellipse))"
    ),
    "centre_error": _uniform(0.001, 0.003, "m", "circle: demo-to-demo sd of the centre, per axis"),
    "trace_height": _uniform(0.0003, 0.0015, "m", "circle: tip height above the table"),
    "direction": Prior("sign", -1.0, 1.0, "", "circle: +1 counter-clockwise, -1 clockwise"),
    # The "feedback" model's own parameters (docs/study.md gives their grounding); drawn after
    # the others, so the earlier fields of every population keep their values.
    "speed_fluctuation": _uniform(
        0.03, 0.08, "relative sd", "feedback model: speed fluctuation within a demonstration"
    ),
    "motor_noise": _uniform(
        0.005, 0.02, "m per m/s", "feedback model: path noise sd per unit of hand speed"
    ),
    "probe_time": _uniform(
        0.4, 1.0, "s", "feedback model: how long one correction is tried under vibration"
    ),
    "wrong_choice": _uniform(
        0.1, 0.3, "probability", "feedback model: a review picks a wrong correction"
    ),
    "correction_step": _uniform(
        0.05, 0.2, "fraction", "feedback model: size of one correction after a review"
    ),
}


SUBJECT_PRIORS: dict[str, dict[str, Prior]] = {
    PEG: {
        "speed": Prior(
            "lognormal",
            0.16,
            0.55,
            "m/s",
            "peg: preferred peak tip speed of the transport (robot limit 0.25)",
            a=0.28,
            b=0.25,
        ),
        **_COMMON_PRIORS,
    },
    CIRCLE: {
        "speed": Prior(
            "normal",
            0.23,
            0.46,
            "m/s",
            "circle: preferred tracing speed; lap period 2 pi 0.08 / speed: mean 1.5 s, "
            "1.09-2.19 s (robot limit 0.25 m/s = 2.0 s per lap)",
            a=0.335,
            b=0.045,
        ),
        **_COMMON_PRIORS,
    },
}
"""Distribution of every :class:`SubjectParams` field, per task.

All fields are drawn for both tasks (fields marked "peg:" / "circle:" are used only there);
only ``speed`` has a task-specific distribution. Summary (m, s, rad):

====================== ======================================== =====================
field                  distribution                             unit
====================== ======================================== =====================
speed (peg)            lognormal median 0.28, log-sd 0.25,      m/s (peak, transport)
                       truncated [0.16, 0.55]
speed (circle)         normal 0.335 sd 0.045, truncated         m/s (tracing)
                       [0.23, 0.46] (lap 1.09-2.19 s)
speed_variability      U(0.03, 0.08)                            log-sd
practice_speedup       U(0, 0.08)                               fraction
tremor_amplitude       U(0.1, 0.5) mm                           m
tremor_frequency       U(8, 12)                                 Hz
drift_std              U(1, 3) mm                               m
drift_time             U(0.5, 1.5)                              s
wobble_std             U(0.005, 0.025)                          rad
reaction_delay         U(0.15, 0.40)                            s
haptic_slowing         U(1.5, 4.0)                              1/s per unit PWM
recovery_time          U(2, 6)                                  s
haptic_memory          U(0.3, 0.7)                              fraction
learning_rate          U(0.3, 0.8)                              fraction
adaptation_noise       U(0.05, 0.25)                            relative sd
speed_margin           U(0.05, 0.15)                            fraction
pace_return            U(0.02, 0.10)                            fraction
clearance              normal 0.255 sd 0.025, truncated         m
                       [0.19, 0.32]
clearance_variability  U(4, 12) mm                              m
lateral_offset         U(-0.22, 0.22)                           m
lateral_variability    U(5, 15) mm                              m
lift_height            U(0.08, 0.11)                            m
precision_speed        U(0.05, 0.10)                            m/s
placement_error        U(2, 6) mm                               m
safe_clearance         U(0.18, 0.21)                            m
haptic_correction      U(1, 3)                                  1/s per unit PWM
margin                 U(5, 25) mm                              m
radius_error           U(1, 3) mm                               m
ellipse                U(0.01, 0.04)                            fraction
centre_error           U(1, 3) mm                               m
trace_height           U(0.3, 1.5) mm                           m
direction              -1 or +1, equal odds                     -
speed_fluctuation      U(0.03, 0.08)                            relative sd
motor_noise            U(0.005, 0.02)                           m per m/s
probe_time             U(0.4, 1.0)                              s
wrong_choice           U(0.1, 0.3)                              probability
correction_step        U(0.05, 0.2)                             fraction
====================== ======================================== =====================
"""


@dataclass(frozen=True)
class SubjectParams:
    """Every parameter of one simulated subject; see :data:`SUBJECT_PRIORS` for their
    distributions, units and meaning."""

    speed: float
    speed_variability: float
    practice_speedup: float
    tremor_amplitude: float
    tremor_frequency: float
    drift_std: float
    drift_time: float
    wobble_std: float
    reaction_delay: float
    haptic_slowing: float
    recovery_time: float
    haptic_memory: float
    learning_rate: float
    adaptation_noise: float
    speed_margin: float
    pace_return: float
    clearance: float
    clearance_variability: float
    lateral_offset: float
    lateral_variability: float
    lift_height: float
    precision_speed: float
    placement_error: float
    safe_clearance: float
    haptic_correction: float
    margin: float
    radius_error: float
    ellipse: float
    centre_error: float
    trace_height: float
    direction: float
    speed_fluctuation: float
    motor_noise: float
    probe_time: float
    wrong_choice: float
    correction_step: float

    @classmethod
    def draw(cls, task: TaskSpec | str, subject: int, population: int = 0) -> SubjectParams:
        """Draw subject ``subject`` (>= 0) of population ``population`` (>= 0) of ``task``
        (spec, short name or env id) from :data:`SUBJECT_PRIORS`.

        Population 0 is ``SeedSequence([subject, seed_code])`` (the task spec's
        ``seed_code``): the default population, whose draws stay fixed so that results
        reproduce; population n > 0 is ``SeedSequence([subject, seed_code,
        POPULATION_TAG, n])``, another draw of people from the same distributions.
        """
        subjects = subjects_spec(task)
        _check_index(subject, "subject")
        _check_index(population, "population")
        words = [subject, subjects.seed_code]
        if population:
            words += [POPULATION_TAG, population]
        rng = np.random.default_rng(np.random.SeedSequence(words))
        priors = SUBJECT_PRIORS[subjects.name]
        return cls(**{f.name: priors[f.name].draw(rng) for f in fields(cls)})


def _check_index(value: int, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
