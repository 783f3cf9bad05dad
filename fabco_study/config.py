"""What a study runs: tasks, subjects, demonstrations, rollouts and training budgets.

The paper's protocol (``docs/study.md``): 15 subjects, spread evenly over the three
feedback conditions (subject k gets :data:`FEEDBACK_CONDITIONS` ``[k % 3]``); every subject
does a ``none`` session first, then one under the assigned condition; 30 demonstrations per
session (peg insertion) or 8 of five laps (circle tracing); 10 (peg) / 5 (circle) evaluation
rollouts per policy.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import fabco_envs
from fabco_demonstrators.simulated import DEFAULT_MODEL, SUBJECT_MODELS
from fabco_dynamics.training import DynamicsTrainingConfig
from fabco_envs.robot_episodes import RobotDataConfig
from fabco_policies.training import LABEL_SOURCES, PolicyTrainingConfig

TASKS = {spec.name: spec.env_id for spec in fabco_envs.TASKS.values()}
"""Short task names (the tasks' specs: CLI, folder names) -> env ids of the shipped tasks."""
FEEDBACK_CONDITIONS = ("visual", "haptic", "visuo-haptic")
"""The assigned conditions; subject k gets ``FEEDBACK_CONDITIONS[k % 3]``."""


ROLLOUT_START_NOISE = 0.004
"""Half-width (m, rad) of the uniform noise on each component of a rollout's start pose:
the peg's 3 mm tip anywhere within ±4 mm of the centre of its 12 mm bore (4.5 mm is free),
as a peg put back by hand would be; the same around the circle's start point. Twice the
envs' default (2 mm / 2 mrad), which is too narrow for a policy's rollouts to differ."""
DESIGNS = ("between", "within")
"""``between``: each subject does one assigned feedback condition (the paper's design);
``within``: each subject does all three, in a counterbalanced order (:func:`condition_order`)."""


def paper_task(task: str) -> str:
    """The paper's task that study task ``task`` runs: the arm's tasks (``peg_arm``,
    ``circle_arm``) are the paper's ``peg`` and ``circle`` on another robot, demonstrated by the
    same people (their spec's ``subjects_of``); they share its budgets and paper figures."""
    return fabco_envs.task_spec(task).subjects_of or task


def assigned_condition(subject: int) -> str:
    """The feedback condition of subject ``subject`` (>= 0)."""
    return FEEDBACK_CONDITIONS[subject % len(FEEDBACK_CONDITIONS)]


def condition_order(subject: int) -> tuple[str, ...]:
    """The within-subject design's order of the feedback conditions for ``subject``: a
    cyclic Latin square (the rotation of :data:`FEEDBACK_CONDITIONS` that starts with
    :func:`assigned_condition`), so over every 3 subjects each condition comes once at each
    position."""
    k = subject % len(FEEDBACK_CONDITIONS)
    return FEEDBACK_CONDITIONS[k:] + FEEDBACK_CONDITIONS[:k]


@dataclass(frozen=True)
class StudyConfig:
    """One study.

    Attributes:
        tasks: short task names (keys of :data:`TASKS`).
        subjects: subjects 0 … subjects-1.
        demonstrations: demonstrations per session, per task (a task missing here takes
            its :func:`paper_task`'s count).
        rollouts: evaluation rollouts per policy, per task (likewise).
        dynamics_episodes: random robot references recorded per task for the dynamics models.
        dynamics_epochs: dynamics training epochs.
        policy_epochs: policy training epochs (None: the library's default).
        seed: seeds everything (robot data, demonstrators, training, rollouts) and is the
            population the simulated subjects are drawn from (seed 0: the population of the
            committed study; each other seed, another 15 people from the same distributions).
        paper_faithful: the paper's own choices where the toolkit's defaults differ: no
            corrective augmentation in policy training, the pose alone as the policy's input
            and the IDM labels as they are (no direction of travel, no label lead, not the
            retimed demonstrations' commands), and the
            paper's estimator (mean over components, one sigma_f) for the feedback and the
            labels.
        rollout_start_noise: :data:`ROLLOUT_START_NOISE`.
        design: :data:`DESIGNS`; the within design adds, per subject, the two other
            feedback conditions after the assigned one (:func:`condition_order`), done by the
            same simulated subject (what it learnt carries over), each with a FABCO policy.
        cell_figures: draw each cell's own figures too (a visual session's feedback figure
            per demonstration, a policy's loss curve, an evaluation's path figures). A
            simulated subject reads its labels and never opens the figure, so they change no
            result, and are not part of :meth:`budget`; the report's figures are always
            drawn.
        subject_model: the simulated subjects' model
            (:data:`fabco_demonstrators.simulated.SUBJECT_MODELS`): ``feedback`` acts only on
            what the feedback shows; ``oracle`` is a reference model, to compare with.
    """

    tasks: tuple[str, ...] = ("peg", "circle")
    subjects: int = 15
    demonstrations: dict[str, int] = field(default_factory=lambda: {"peg": 30, "circle": 8})
    rollouts: dict[str, int] = field(default_factory=lambda: {"peg": 10, "circle": 5})
    dynamics_episodes: int = RobotDataConfig.episodes
    dynamics_epochs: int = DynamicsTrainingConfig.epochs
    policy_epochs: int | None = None
    seed: int = field(
        default=0,
        metadata={
            "help": "seeds everything (robot data, demonstrators, training, rollouts) and "
            "picks the population of simulated subjects"
        },
    )
    paper_faithful: bool = field(
        default=False,
        metadata={
            "help": "the paper's choices: no corrective augmentation, the pose alone, the "
            "labels as they are, the paper's estimator"
        },
    )
    policy_history: int = field(
        default=PolicyTrainingConfig.history,
        metadata={
            "help": "the policies' direction-of-travel window (0: the pose alone; 3: the "
            "direction of travel; --paper-faithful: 0)",
            "minimum": 0,
        },
    )
    policy_labels: str = field(
        default=PolicyTrainingConfig.labels,
        metadata={
            "help": "what the policies learn: idm (the dataset's actions) or commands (the "
            "demonstrations' commands, retimed to the robot's speed; --paper-faithful: idm)",
            "choices": LABEL_SOURCES,
        },
    )
    rollout_start_noise: float = field(
        default=ROLLOUT_START_NOISE,
        metadata={"help": "half-width (m, rad) of the uniform noise on each start-pose component"},
    )
    design: str = field(
        default="between",
        metadata={
            "help": "between: one assigned feedback condition per subject (the paper's); "
            "within: every subject does all three, in counterbalanced order",
            "choices": DESIGNS,
        },
    )
    cell_figures: bool = field(
        default=False,
        metadata={
            "help": "also draw each cell's figures (feedback per demonstration, loss curves, "
            "rollout paths); they change no result"
        },
    )
    subject_model: str = field(
        default=DEFAULT_MODEL,
        metadata={
            "help": "simulated subjects: feedback (act only on what the feedback shows) or "
            "oracle (the earlier model, which reads the robot's limit and workspace)",
            "choices": SUBJECT_MODELS,
        },
    )

    def __post_init__(self) -> None:
        if unknown := [t for t in self.tasks if t not in TASKS]:
            raise ValueError(f"unknown tasks {unknown}; known: {sorted(TASKS)}")
        if not self.tasks:
            raise ValueError("no tasks")
        if self.subjects < 1:
            raise ValueError(f"subjects must be >= 1, got {self.subjects}")
        for name in ("demonstrations", "rollouts"):
            counts = dict(getattr(self, name))
            for t in self.tasks:
                if t not in counts and paper_task(t) in counts:
                    counts[t] = counts[paper_task(t)]
            object.__setattr__(self, name, counts)
            if missing := [t for t in self.tasks if t not in counts]:
                raise ValueError(f"{name} lacks tasks {missing}")
            if any(counts[t] < 1 for t in self.tasks):
                raise ValueError(f"{name} must be >= 1 per task, got {counts}")
        if min(self.demonstrations[t] for t in self.tasks) < 2:
            raise ValueError("a session needs >= 2 demonstrations (the first-half ablation)")
        if self.dynamics_episodes < 1 or self.dynamics_epochs < 1 or self.seed < 0:
            raise ValueError("dynamics_episodes and dynamics_epochs must be >= 1, seed >= 0")
        if not 0.0 <= self.rollout_start_noise < 0.0045:
            raise ValueError("rollout_start_noise must be in [0, 0.0045) m: the peg's bore")
        if self.design not in DESIGNS:
            raise ValueError(f"design must be one of {DESIGNS}, got {self.design!r}")
        if self.subject_model not in SUBJECT_MODELS:
            raise ValueError(f"subject_model must be one of {SUBJECT_MODELS}")
        if self.policy_history < 0 or self.policy_labels not in LABEL_SOURCES:
            raise ValueError(
                f"policy_history must be >= 0 and policy_labels one of {LABEL_SOURCES}, got "
                f"{self.policy_history!r}, {self.policy_labels!r}"
            )
        if self.policy_epochs is not None and self.policy_epochs < 1:
            raise ValueError(f"policy_epochs must be >= 1, got {self.policy_epochs}")

    @classmethod
    def full(
        cls, tasks: tuple[str, ...] = ("peg", "circle"), subjects: int = 15, seed: int = 0
    ) -> StudyConfig:
        """The paper's study (15 subjects, 30 / 8 demonstrations, 10 / 5 rollouts)."""
        return cls(tasks=tasks, subjects=subjects, seed=seed)

    @classmethod
    def quick(
        cls, tasks: tuple[str, ...] = ("peg", "circle"), subjects: int = 3, seed: int = 0
    ) -> StudyConfig:
        """A smoke-sized study (one subject per condition, few demonstrations, small budgets)
        that runs in minutes on a small CPU. Its numbers are not results."""
        return cls(
            tasks=tasks,
            subjects=subjects,
            demonstrations={"peg": 6, "circle": 2},
            rollouts={"peg": 5, "circle": 3},
            dynamics_episodes=80,
            dynamics_epochs=30,
            policy_epochs=100,
            seed=seed,
        )

    def subject_conditions(self) -> dict[int, str]:
        """Subject -> assigned feedback condition (within design: the first one done)."""
        return {k: assigned_condition(k) for k in range(self.subjects)}

    def subject_orders(self) -> dict[int, tuple[str, ...]]:
        """Subject -> the feedback conditions it does, in order (between design: one)."""
        if self.design == "within":
            return {k: condition_order(k) for k in range(self.subjects)}
        return {k: (assigned_condition(k),) for k in range(self.subjects)}

    def budget(self) -> dict[str, Any]:
        """The settings a finished cell's result depends on (everything but which tasks and
        subjects, and whether cells draw figures)."""
        data = asdict(self)
        del data["tasks"], data["subjects"], data["cell_figures"]
        return data

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON."""
        return asdict(self) | {"tasks": list(self.tasks)}
