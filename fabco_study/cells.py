"""The study's stages and cells, and the runner that executes them (resumably, in parallel).

Stages, each depending only on the one before:

1. ``dynamics`` — per task: robot data + FDM/IDM (``train_dynamics_models``), trained once
   and reused; skipped when its folder already holds models.
2. ``sessions`` — per (task, subject, condition): a simulated subject's demonstrations
   (``record_session``), the ``none`` session and the assigned feedback one; the cell keeps
   per-demonstration facts (mean f_t, vibration share, task checks, mean speed, DTW to the
   session's mean motion). Within design: the two later feedback sessions of a subject
   (``period`` 1, 2) run after its first, each by the subject that did the earlier ones.
3. ``policies`` — per session: BCO on ``none`` (FPL off, all data); on the assigned
   condition FABCO (FPL on, all data), FABCO w/o FPL, and both on the first half; within
   design: FABCO on each later session too.
4. ``evaluations`` — per policy: rollouts on the simulated robot (``evaluate_policy_dir``)
   with that session's demonstrations as the Hausdorff reference.

Every cell writes its result as a small JSON under ``S/cells/<stage>/<task>/<name>.json``,
atomically, at its very end; a cell whose JSON exists is never run again, so a study killed
at any point resumes where it stopped. :mod:`fabco_study.runner` runs them.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_demonstrators.simulated import SimulatedDemonstrator
from fabco_dynamics.models import DynamicsModels
from fabco_envs.metrics import dtw_distance
from fabco_envs.robot import RobotLimits
from fabco_pipelines.recording import record_session
from fabco_pipelines.workflows import (
    evaluate_policy_dir,
    train_dynamics_models,
    train_policy_from_dataset,
)
from fabco_policies.training import (
    CORRECTIVE_NOISE,
    NoFeasibleStepsError,
    PolicyTrainingConfig,
)
from fabco_study.config import TASKS, StudyConfig

STAGES = ("dynamics", "sessions", "policies", "evaluations")
CONDITION_SEEDS = {"none": 0, "visual": 1, "haptic": 2, "visuo-haptic": 3}
"""Offset of each condition's demonstrator seed: a subject's sessions differ in their
demo-to-demo draws, as a person's do."""
POLICY_VARIANTS: dict[str, tuple[bool, str]] = {
    "bco": (False, "all"),
    "fabco": (True, "all"),
    "fabco-no-fpl": (False, "all"),
    "fabco-half": (True, "first-half"),
    "fabco-half-no-fpl": (False, "first-half"),
}
"""Variant -> (feasibility-aware policy learning, episodes). ``bco`` learns from the ``none``
session, the others from the assigned feedback session."""
LATER_VARIANTS = ("fabco",)
"""The within design's policies on the feedback sessions after the assigned one."""
DTW_POINTS = 200
"""Points each demonstration is resampled to (uniform in time) for the DTW variability."""
STUDY_FILE = "study.json"
LEGACY_BUDGET = {"policy_history": 0, "policy_labels": "idm"}
"""The budget of these settings for a study folder whose ``study.json`` does not record them
(the pose alone as the policy's input, the IDM's labels), for :func:`check_study_folder`."""


@dataclass(frozen=True)
class Cell:
    """One unit of work: a stage applied to a task (and subject, condition, policy variant)."""

    stage: str
    task: str
    subject: int | None = None
    condition: str | None = None
    variant: str | None = None
    period: int = 0
    """Within design: the position of ``condition`` in the subject's order (0: assigned)."""

    @property
    def name(self) -> str:
        """File-safe name, unique within its stage and task."""
        if self.stage == "dynamics":
            return "dynamics"
        if self.stage == "sessions":
            return f"subject{self.subject:02d}-{self.condition}"
        if self.period:
            return f"subject{self.subject:02d}-{self.condition}-{self.variant}"
        return f"subject{self.subject:02d}-{self.variant}"

    def result_path(self, root: Path) -> Path:
        """Where the cell's JSON result goes in study folder ``root``."""
        return root / "cells" / self.stage / self.task / f"{self.name}.json"

    def folder(self, root: Path) -> Path:
        """The cell's own output folder (models, dataset, policy or rollouts)."""
        if self.stage == "dynamics":
            return root / "dynamics" / self.task
        return root / self.stage / self.task / self.name


def session_of(cell: Cell) -> Cell:
    """The session cell whose demonstrations a policy or evaluation cell uses."""
    if cell.variant == "bco":
        return Cell("sessions", cell.task, cell.subject, "none")
    return Cell("sessions", cell.task, cell.subject, cell.condition, period=cell.period)


def study_cells(config: StudyConfig) -> dict[str, list[Cell]]:
    """Every cell of ``config``, per stage (in :data:`STAGES` order)."""
    cells: dict[str, list[Cell]] = {stage: [] for stage in STAGES}
    for task in config.tasks:
        cells["dynamics"].append(Cell("dynamics", task))
        for subject, condition in config.subject_conditions().items():
            for session in ("none", condition):
                cells["sessions"].append(Cell("sessions", task, subject, session))
            for variant in POLICY_VARIANTS:
                for stage in ("policies", "evaluations"):
                    cells[stage].append(Cell(stage, task, subject, condition, variant))
            for period, later in enumerate(config.subject_orders()[subject][1:], start=1):
                cells["sessions"].append(Cell("sessions", task, subject, later, period=period))
                for variant in LATER_VARIANTS:
                    for stage in ("policies", "evaluations"):
                        cells[stage].append(Cell(stage, task, subject, later, variant, period))
    return cells


def read_result(cell: Cell, root: Path) -> dict[str, Any]:
    """A finished cell's JSON result."""
    return json.loads(cell.result_path(root).read_text())


def _write_atomic(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    partial.write_text(json.dumps(data, indent=2))
    os.replace(partial, path)


# ---------------------------------------------------------------------- the cell functions
PAPER_ESTIMATOR_DIR = "paper_estimator"
"""Subfolder of a dynamics cell with the same networks under the paper's estimator."""


def estimator_folder(config: StudyConfig, root: Path, task: str) -> Path:
    """The dynamics models the sessions of ``task`` label and give feedback with: the
    default estimator, or the paper's in a paper-faithful study."""
    folder = Cell("dynamics", task).folder(root)
    return folder / PAPER_ESTIMATOR_DIR if config.paper_faithful else folder


def _dynamics(cell: Cell, config: StudyConfig, root: Path) -> dict[str, Any]:
    folder = cell.folder(root)
    trained = (folder / "config.json").is_file() and (folder / "model.safetensors").is_file()
    if trained and (folder / "report.json").is_file():
        report = json.loads((folder / "report.json").read_text())
        result = {"reused": True, "report": report}
    else:
        run = train_dynamics_models(
            TASKS[cell.task],
            folder,
            episodes=config.dynamics_episodes,
            seed=config.seed,
            epochs=config.dynamics_epochs,
            progress=False,
        )
        report, result = run.report, {"reused": False, "report": run.report}
    if config.paper_faithful:
        sigma = report["paper_estimator"]["sigma_f"]
        models = DynamicsModels.from_pretrained(folder).with_estimator("paper", sigma)
        models.save_pretrained(estimator_folder(config, root, str(cell.task)))
    return result


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    """``points`` (T, d) resampled to (n, d), uniformly in normalised time."""
    old = np.linspace(0.0, 1.0, len(points))
    new = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(new, old, points[:, d]) for d in range(points.shape[1])], axis=1)


def demonstration_facts(root: Path) -> list[dict[str, Any]]:
    """Per demonstration of the session dataset at ``root``, in order: index, length
    (steps), mean f_t, share of steps with vibration (s_PWM > 0), the env's task checks,
    mean and peak tip speed (m/s), share of steps above the robot's speed limit, and the exact
    DTW distance (m, summed along the path) between the demonstration and the session's mean
    motion, both resampled to :data:`DTW_POINTS` points (the paper's variability measure)."""
    sidecar = read_sidecar(root)
    fps = float(sidecar.get("fps", 20.0))
    limit = RobotLimits.from_dict(sidecar["robot_limits"]).max_linear_speed
    episodes = load_episodes(root, required=("observation.state", "feasibility", "haptic.pwm"))
    positions = [e["observation.state"][:, :3].astype(np.float64) for e in episodes]
    normalised = [_resample(p, DTW_POINTS) for p in positions]
    mean_motion = np.mean(normalised, axis=0)
    facts = []
    for e, p, q in zip(episodes, positions, normalised, strict=True):
        entry = sidecar["episodes"][str(e["episode_index"])]
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) * fps
        facts.append(
            {
                "index": int(entry["demonstration_index"]),
                "length": len(p),
                "mean_f": float(e["feasibility"].mean()),
                "vibration_share": float(np.mean(e["haptic.pwm"] > 0)),
                "success": bool(entry["success"]),
                "workspace_violation": bool(entry["workspace_violation"]),
                "obstacle_contact": bool(entry["obstacle_contact"]),
                "mean_speed": float(speed.mean()) if len(speed) else 0.0,
                "peak_speed": float(speed.max()) if len(speed) else 0.0,
                "over_speed_share": float(np.mean(speed > limit)) if len(speed) else 0.0,
                "dtw": dtw_distance(mean_motion, q),
            }
        )
    return sorted(facts, key=lambda f: f["index"])


def _session(cell: Cell, config: StudyConfig, root: Path) -> dict[str, Any]:
    """A session; in the within design a later one is done by the simulated subject that did
    the earlier ones (it re-performs them from their datasets, which restores what it learnt,
    then demonstrates this one)."""
    folder = cell.folder(root)
    assert cell.subject is not None and cell.condition is not None
    order = config.subject_orders()[cell.subject]
    sessions = [Cell("sessions", cell.task, cell.subject, c, period=j) for j, c in enumerate(order)]
    simulated = None
    if cell.period:
        simulated = SimulatedDemonstrator(
            TASKS[cell.task], cell.subject, population=config.seed, model=config.subject_model
        )
    for session in sessions[: cell.period] + [cell]:
        assert session.condition is not None
        record_session(
            TASKS[cell.task],
            session.condition,
            f"sim:{config.subject_model}",
            subject=cell.subject,
            episodes=config.demonstrations[cell.task],
            dynamics=estimator_folder(config, root, cell.task),
            dynamics_label=estimator_folder(config, Path(), cell.task).as_posix(),
            root=session.folder(root),
            figures_dir=folder.parent / "figures",
            seed=config.seed + CONDITION_SEEDS[session.condition],
            population=config.seed,
            progress=False,
            simulated=simulated,
            figures=config.cell_figures,
            # A cell is redone whole when it stops, so one commit per session is enough.
            commit_every=config.demonstrations[cell.task],
        )
    result = {"dataset": str(folder), "demonstrations": demonstration_facts(folder)}
    return result | {"period": cell.period, "order": list(order)}


def _policy(cell: Cell, config: StudyConfig, root: Path) -> dict[str, Any]:
    fpl, episodes = POLICY_VARIANTS[str(cell.variant)]
    session = session_of(cell)
    try:
        run = train_policy_from_dataset(
            session.folder(root),
            cell.folder(root),
            fpl=fpl,
            episodes=episodes,
            seed=config.seed,
            epochs=config.policy_epochs,
            corrective_noise=None if config.paper_faithful else CORRECTIVE_NOISE,
            history=0 if config.paper_faithful else config.policy_history,
            label_lead=0.0 if config.paper_faithful else PolicyTrainingConfig.label_lead,
            labels="idm" if config.paper_faithful else config.policy_labels,
            progress=False,
            figures=config.cell_figures,
        )
    except NoFeasibleStepsError as err:
        # FPL rejecting every selected step is a result of the data, not a crash.
        return {"trained": False, "reason": str(err), "fpl": fpl, "episodes": episodes}
    return {"trained": True, "fpl": fpl, "episodes": episodes, "training": run.report}


def _evaluation(cell: Cell, config: StudyConfig, root: Path) -> dict[str, Any]:
    policy_cell = Cell(
        "policies", cell.task, cell.subject, cell.condition, cell.variant, cell.period
    )
    policy = read_result(policy_cell, root)
    rollouts = config.rollouts[cell.task]
    if not policy["trained"]:
        per_episode = [
            {"episode_ix": i, "success": False, "failure": "no_policy", "hausdorff": None}
            for i in range(rollouts)
        ]
        return {"trained": False, "per_episode": per_episode, "aggregated": {"pc_success": 0.0}}
    folder = cell.folder(root)
    info = evaluate_policy_dir(
        policy_cell.folder(root),
        TASKS[cell.task],
        folder,
        episodes=rollouts,
        reference_dataset=session_of(cell).folder(root),
        seed=config.seed,
        progress=False,
        start_noise=config.rollout_start_noise,
        figures=config.cell_figures,
    )
    paths = info.pop("paths")
    np.savez_compressed(folder / "paths.npz", *paths)
    return {"trained": True, "per_episode": info["per_episode"], "aggregated": info["aggregated"]}


_STAGE_FUNCTIONS: dict[str, Callable[[Cell, StudyConfig, Path], dict[str, Any]]] = {
    "dynamics": _dynamics,
    "sessions": _session,
    "policies": _policy,
    "evaluations": _evaluation,
}


def run_cell(cell: Cell, config: StudyConfig, root: str | Path) -> dict[str, Any]:
    """Run one cell in study folder ``root`` and write its JSON (atomically, at the end).

    The result gets the cell's identity and ``elapsed_s`` (wall time, s). numpy's BLAS runs
    on one thread inside a cell: its thread count changes the last digits of its sums, so
    this keeps a cell's result the same wherever it runs (inline, in a pool, on Ray)."""
    root = Path(root)
    start = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        result = _STAGE_FUNCTIONS[cell.stage](cell, config, root)
    result = {
        "cell": {
            "stage": cell.stage,
            "task": cell.task,
            "subject": cell.subject,
            "condition": cell.condition,
            "variant": cell.variant,
            "period": cell.period,
        },
        **result,
        "elapsed_s": time.perf_counter() - start,
    }
    _write_atomic(cell.result_path(root), result)
    return result


def check_study_folder(config: StudyConfig, root: Path) -> None:
    """Record ``config``'s budget in ``root/study.json``, or refuse a folder whose finished
    cells were computed with another budget (demonstrations, rollouts, epochs, seed)."""
    path = root / STUDY_FILE
    if path.is_file():
        budget = json.loads(json.dumps(config.budget()))
        saved = json.loads(path.read_text())["budget"]
        stored = {k: v for k, v in LEGACY_BUDGET.items() if k in budget} | saved
        if stored != budget:
            raise ValueError(
                f"{root} holds a study with another budget {stored}; "
                f"use a new --output-dir for {config.budget()}"
            )
    else:
        _write_atomic(path, {"budget": config.budget()})
