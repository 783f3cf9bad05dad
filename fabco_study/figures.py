"""The study's figures: per-demonstration feasibility, DTW distances and the demonstrated paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from fabco_envs.scene import draw_scene
from fabco_envs.tasks import task_spec
from fabco_study.cells import Cell, read_result
from fabco_study.config import FEEDBACK_CONDITIONS, TASKS, StudyConfig
from fabco_study.results import demonstration_sessions

COLOURS = {
    "none": "tab:gray",
    "visual": "tab:blue",
    "haptic": "tab:orange",
    "visuo-haptic": "tab:green",
}


# ---------------------------------------------------------------------- figures
def _new_figure(size: tuple[float, float]) -> Figure:
    figure = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _per_demo_figure(
    per_demo: dict[str, dict[str, list]], ylabel: str, title: str, path: Path, line: float | None
) -> Path:
    figure = _new_figure((7, 4))
    ax = figure.add_subplot()
    for condition, series in per_demo.items():
        x = np.arange(1, len(series["mean"]) + 1)
        mean = np.asarray(series["mean"])
        sd = np.array([np.nan if s is None else s for s in series["sd"]])
        ax.plot(x, mean, marker="o", ms=3, color=COLOURS[condition], label=condition)
        ax.fill_between(x, mean - sd, mean + sd, color=COLOURS[condition], alpha=0.15)
    if line is not None:
        ax.axhline(line, color="tab:red", ls="--", lw=1, label="robot speed limit")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("demonstration")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    figure.savefig(path, dpi=100)
    return path


def _dtw_figure(config: StudyConfig, root: Path, task: str, path: Path) -> Path:
    sessions = demonstration_sessions(config, root, task)
    figure = _new_figure((7, 4))
    ax = figure.add_subplot()
    names = list(sessions)
    ax.boxplot(
        [[d["dtw"] for s in sessions[c].values() for d in s] for c in names], tick_labels=names
    )
    ax.set_ylabel("DTW to the session's mean motion (m)")
    ax.set_title(f"{TASKS[task]}: variability of demonstrations")
    ax.grid(True, alpha=0.3)
    figure.savefig(path, dpi=100)
    return path


def _paths_figure(config: StudyConfig, root: Path, task: str, path: Path) -> Path:
    """Executed tip paths of every policy of each method (all subjects), one panel each."""
    panels = [("bco", FEEDBACK_CONDITIONS, "BCO (No FB)")]
    panels += [("fabco", (c,), f"FABCO, {c}") for c in FEEDBACK_CONDITIONS]
    panels += [
        ("fabco-no-fpl", ("visuo-haptic",), "FABCO w/o FPL, full, visuo-haptic"),
        ("fabco-half", ("visuo-haptic",), "FABCO, first half, visuo-haptic"),
        ("fabco-half-no-fpl", ("visuo-haptic",), "FABCO w/o FPL, first half, visuo-haptic"),
    ]
    spec = task_spec(task)
    h, v = spec.figure_views[0]
    figure = _new_figure((16, 7))
    for n, (variant, conditions, title) in enumerate(panels):
        ax = figure.add_subplot(2, 4, n + 1)
        draw_scene(ax, spec, (h, v))
        for subject, condition in config.subject_conditions().items():
            if condition not in conditions:
                continue
            cell = Cell("evaluations", task, subject, condition, variant)
            result = read_result(cell, root)
            if not result["trained"]:
                continue
            with np.load(cell.folder(root) / "paths.npz") as data:
                tips = [data[k] for k in data.files]
            for tip, e in zip(tips, result["per_episode"], strict=True):
                colour = "tab:green" if e["success"] else "tab:red"
                ax.plot(tip[:, h], tip[:, v], color=colour, lw=0.8, alpha=0.7)
        ax.set_title(title, fontsize="small")
        ax.set_xlabel(f"{'xyz'[h]} (m)")
        ax.set_ylabel(f"{'xyz'[v]} (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    figure.suptitle(f"{TASKS[task]}: robot paths (green success, red failure; dashed workspace)")
    figure.savefig(path, dpi=90)
    return path
