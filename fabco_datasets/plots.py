"""Visual feedback after a demonstration: one PNG per demonstration.

Top row: the tip path in two projections (x–z and x–y), each segment coloured by the overall
feasibility f_t (0 red … 1 green), with the task workspace drawn as a box. Below: the
pose-level feasibility f_{t,d} over time, one small panel per pose component (x … yaw), with
the step threshold κ drawn and the steps below it shaded. Built on ``matplotlib.figure.Figure``
with the Agg canvas (no pyplot, no global state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from fabco_datasets.schema import POSE_NAMES
from fabco_envs.scene import workspace_patch

CMAP = "RdYlGn"
"""Colour map of f_t: 0 red, 0.5 yellow, 1 green."""
PROJECTIONS = ((0, 2), (0, 1))
"""Pose components (horizontal, vertical) of the two path views: x–z (side) and x–y (top)."""


def feedback_figure(
    poses: np.ndarray,
    f_t: np.ndarray,
    f_td: np.ndarray,
    *,
    workspace: tuple[np.ndarray, np.ndarray] | None = None,
    title: str = "",
    fps: int = 20,
    kappa: float = 0.7,
) -> Figure:
    """The feedback figure of one demonstration.

    ``poses`` (T, 6) in m/rad, ``f_t`` (T,) and ``f_td`` (T, 6) in [0, 1], ``workspace``
    ``(low (3,), high (3,))`` in m, ``fps`` the frame rate (Hz) of the time axis, ``kappa`` the
    step threshold drawn on the f_{t,d} panels. Axes: the two path views, their colour bar,
    then the six f_{t,d} panels.
    """
    poses, f_t, f_td = (np.asarray(a, dtype=float) for a in (poses, f_t, f_td))
    length = len(poses)
    if poses.shape != (length, 6) or f_t.shape != (length,) or f_td.shape != (length, 6):
        raise ValueError(
            f"expected poses (T, 6), f_t (T,), f_td (T, 6); got {poses.shape}, {f_t.shape}, "
            f"{f_td.shape}"
        )
    if length == 0:
        raise ValueError("no frames to plot")
    figure = Figure(figsize=(12, 8), layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(3, 6, height_ratios=(2.2, 1, 1))
    norm = Normalize(0.0, 1.0)
    for column, (h, v) in enumerate(PROJECTIONS):
        ax = figure.add_subplot(grid[0, 3 * column : 3 * column + 3])
        points = poses[:, (h, v)]
        segments = np.stack([points[:-1], points[1:]], axis=1)
        lines = LineCollection(segments, cmap=CMAP, norm=norm, linewidths=2.5)
        lines.set_array((f_t[:-1] + f_t[1:]) / 2)
        ax.add_collection(lines)
        ax.scatter(*points[0], marker="o", s=40, color="black", zorder=3, label="start")
        ax.scatter(*points[-1], marker="s", s=40, color="black", zorder=3, label="end")
        if workspace is not None:
            low, high = (np.asarray(b, dtype=float) for b in workspace)
            ax.add_patch(workspace_patch(low, high, (h, v), edgecolor="0.3"))
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{POSE_NAMES[h]} (m)")
        ax.set_ylabel(f"{POSE_NAMES[v]} (m)")
        ax.set_title(f"tip path, {POSE_NAMES[h]}–{POSE_NAMES[v]}")
        ax.legend(loc="best", fontsize="small")
    colorbar = figure.colorbar(lines, ax=figure.axes[:2], shrink=0.9)
    colorbar.set_label("feasibility $f_t$")
    time = np.arange(length) / fps
    first = None
    for d, name in enumerate(POSE_NAMES):
        ax = figure.add_subplot(grid[1 + d // 3, 2 * (d % 3) : 2 * (d % 3) + 2], sharey=first)
        first = first or ax
        ax.plot(time, f_td[:, d], color="tab:blue", linewidth=1.2)
        ax.axhline(kappa, color="tab:red", linestyle="--", linewidth=1, label=f"κ = {kappa:g}")
        ax.fill_between(time, 0, 1, where=f_td[:, d] < kappa, color="tab:red", alpha=0.15)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"$f_{{t,{name}}}$", fontsize="medium")
        ax.set_xlabel("time (s)")
        if d % 3 == 0:
            ax.set_ylabel("feasibility")
        if d == 0:
            ax.legend(loc="lower left", fontsize="small")
    if title:
        figure.suptitle(title)
    return figure


def plot_feedback(
    poses: np.ndarray,
    f_t: np.ndarray,
    f_td: np.ndarray,
    path: str | Path,
    *,
    workspace: tuple[np.ndarray, np.ndarray] | None = None,
    title: str = "",
    fps: int = 20,
    kappa: float = 0.7,
) -> Path:
    """Save :func:`feedback_figure` of one demonstration as a PNG at ``path``; returns it."""
    figure = feedback_figure(
        poses, f_t, f_td, workspace=workspace, title=title, fps=fps, kappa=kappa
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png", dpi=100)
    figure.clear()
    return path
