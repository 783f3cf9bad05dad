"""Visual feedback after a demonstration: one PNG per demonstration.

Top row: the tip path in two projections (x–z and x–y), each segment coloured by the overall
feasibility f_t (0 red … 1 green), with the task workspace drawn as a box. Below: the
pose-level feasibility f_{t,d} over time, one small panel per pose component (x … yaw), with
the step threshold κ drawn and the steps below it shaded. With the subject's earlier
demonstrations of the session (``previous_mean_f``), a small trend panel at the top right
shows the mean f_t of each demonstration so far, this one highlighted, and the change
against the previous one and against the mean of the earlier ones. With ``next_start``, the
path views mark where the next demonstration should start. Built on ``matplotlib.figure.Figure``
with the Agg canvas (no pyplot, no global state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from fabco_datasets.schema import POSE_NAMES
from fabco_envs.scene import workspace_patch
from fabco_feasibility.scores import DEFAULT_KAPPA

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
    kappa: float = DEFAULT_KAPPA,
    previous_mean_f: list[float] | tuple[float, ...] | None = None,
    next_start: np.ndarray | None = None,
) -> Figure:
    """The feedback figure of one demonstration.

    ``poses`` (T, 6) in m/rad, ``f_t`` (T,) and ``f_td`` (T, 6) in [0, 1], ``workspace``
    ``(low (3,), high (3,))`` in m, ``fps`` the frame rate (Hz) of the time axis, ``kappa`` the
    step threshold drawn on the f_{t,d} panels, ``previous_mean_f`` the mean f_t of the
    subject's earlier demonstrations in the session (oldest first; None: no trend panel),
    ``next_start`` the pose (6,) where the next demonstration starts (None: not marked).
    Axes: the two path views, their colour bar, the six f_{t,d} panels, then (with
    ``previous_mean_f``) the trend panel and the change panel.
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
    trend = previous_mean_f is not None
    figure = Figure(figsize=(15 if trend else 12, 8), layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(3, 8 if trend else 6, height_ratios=(2.2, 1, 1))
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
        if next_start is not None:
            ax.scatter(
                *np.asarray(next_start, dtype=float)[[h, v]],
                marker="*",
                s=220,
                color="tab:blue",
                edgecolor="black",
                zorder=4,
                label="start the next one here",
            )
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
    if trend:
        _trend_panels(figure, grid, [float(v) for v in previous_mean_f], float(f_t.mean()), kappa)
    if title:
        figure.suptitle(title)
    return figure


def _trend_panels(
    figure: Figure, grid: object, previous: list[float], current: float, kappa: float
) -> None:
    """Mean f_t per demonstration of the session (this one highlighted) and the change."""
    ax = figure.add_subplot(grid[0, 6:8])
    numbers = np.arange(1, len(previous) + 2)
    values = [*previous, current]
    ax.plot(numbers, values, color="0.6", marker="o", markersize=4, linewidth=1)
    ax.scatter(numbers[-1], current, s=90, color="tab:blue", zorder=3, label="this one")
    ax.axhline(kappa, color="tab:red", linestyle="--", linewidth=1)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(0.5, len(values) + 0.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.tick_right()  # keeps its label clear of the colour bar on its left
    ax.yaxis.set_label_position("right")
    ax.set_xlabel("demonstration in this session")
    ax.set_ylabel("mean $f_t$")
    ax.set_title("your demonstrations so far")
    ax.legend(loc="lower right", fontsize="small")
    text_ax = figure.add_subplot(grid[1:, 6:8])
    text_ax.set_axis_off()
    lines = [f"this one: mean $f_t$ = {current:.3f}"]
    if previous:
        change = current - previous[-1]
        lines.append(f"{change:+.3f} against the previous one")
        if len(previous) > 1:
            lines.append(f"{current - float(np.mean(previous)):+.3f} against your earlier mean")
        lines.append("better" if change > 0 else "worse" if change < 0 else "the same")
    else:
        lines.append("the first of the session")
    text_ax.text(0.0, 0.9, "\n".join(lines), va="top", ha="left", fontsize="medium")


def plot_feedback(
    poses: np.ndarray,
    f_t: np.ndarray,
    f_td: np.ndarray,
    path: str | Path,
    *,
    workspace: tuple[np.ndarray, np.ndarray] | None = None,
    title: str = "",
    fps: int = 20,
    kappa: float = DEFAULT_KAPPA,
    previous_mean_f: list[float] | tuple[float, ...] | None = None,
    next_start: np.ndarray | None = None,
) -> Path:
    """Save :func:`feedback_figure` of one demonstration as a PNG at ``path``; returns it."""
    figure = feedback_figure(
        poses,
        f_t,
        f_td,
        workspace=workspace,
        title=title,
        fps=fps,
        kappa=kappa,
        previous_mean_f=previous_mean_f,
        next_start=next_start,
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png", dpi=100)
    figure.clear()
    return path
