"""Figures of robot rollouts: executed tip paths in the task scene (x-z and x-y views).

Like the paper's robot-motion figures: the workspace box (dashed), the obstacles (peg
insertion: the wall, grey), the drawn circle (circle tracing), the demonstrated paths (thin,
grey) and the executed paths (green: success, red: failure). Matplotlib ``Figure`` objects
with the Agg canvas only (no pyplot, no display).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from fabco_envs import CIRCLE_TRACING_ID, ENV_CLASSES, PEG_INSERTION_ID
from fabco_envs.circle_tracing import drawn_circle

# Peg insertion's wall and vials as (x, y, z) centre and half sizes (m), from its scene file.
_PEG_BOXES = {
    "obstacle": ((0.0, 0.0, 0.075), (0.01, 0.2, 0.075)),
    "vial": ((-0.15, 0.0, 0.03), (0.008, 0.008, 0.03)),
    "start vial": ((0.15, 0.0, 0.03), (0.008, 0.008, 0.03)),
}


def workspace_patch(
    low: np.ndarray, high: np.ndarray, axes: tuple[int, int], edgecolor: str = "black"
) -> Rectangle:
    """The workspace box (corners ``low``, ``high``, m) projected on the plane of ``axes``
    (two of 0, 1, 2 for x, y, z), as a dashed outline labelled "workspace"."""
    a, b = axes
    return Rectangle(
        (low[a], low[b]),
        high[a] - low[a],
        high[b] - low[b],
        fill=False,
        linestyle="--",
        edgecolor=edgecolor,
        label="workspace",
    )


def _draw_scene(ax, env_id: str, axes: tuple[int, int]) -> None:
    env_class = ENV_CLASSES[env_id]
    ax.add_patch(workspace_patch(env_class.workspace_low, env_class.workspace_high, axes))
    a, b = axes
    if env_id == PEG_INSERTION_ID:
        for name, (centre, half) in _PEG_BOXES.items():
            ax.add_patch(
                Rectangle(
                    (centre[a] - half[a], centre[b] - half[b]),
                    2 * half[a],
                    2 * half[b],
                    color="0.5" if name == "obstacle" else "0.75",
                    alpha=0.6,
                    label=name if name == "obstacle" else None,
                )
            )
    elif env_id == CIRCLE_TRACING_ID:
        circle = drawn_circle()
        ax.plot(circle[:, a], circle[:, b], color="tab:blue", lw=1, ls=":", label="drawn circle")


def plot_rollouts(
    env_id: str,
    paths: list[np.ndarray],
    successes: list[bool],
    path: str | Path,
    *,
    references: list[np.ndarray] | None = None,
    title: str | None = None,
) -> Path:
    """Save the executed tip ``paths`` (each (T, 3), m) of ``env_id`` as a two-view PNG.

    ``successes`` colours each path; ``references`` are demonstrated paths ((N, 3), m).
    """
    if len(paths) != len(successes):
        raise ValueError(f"{len(paths)} paths but {len(successes)} success flags")
    fig = Figure(figsize=(11, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    views = (("x", "z", (0, 2)), ("x", "y", (0, 1)))
    for n, (xa, ya, axes) in enumerate(views):
        ax = fig.add_subplot(1, 2, n + 1)
        _draw_scene(ax, env_id, axes)
        for i, ref in enumerate(references or []):
            ax.plot(
                ref[:, axes[0]],
                ref[:, axes[1]],
                color="0.6",
                lw=0.6,
                label="demonstrations" if i == 0 else None,
            )
        labelled: set[bool] = set()
        for tip, ok in zip(paths, successes, strict=True):
            ax.plot(
                tip[:, axes[0]],
                tip[:, axes[1]],
                color="tab:green" if ok else "tab:red",
                lw=1.2,
                label=None if ok in labelled else ("success" if ok else "failure"),
            )
            ax.plot(tip[0, axes[0]], tip[0, axes[1]], "o", color="black", ms=3)
            labelled.add(ok)
        ax.set_xlabel(f"{xa} (m)")
        ax.set_ylabel(f"{ya} (m)")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{xa}-{ya} view")
        if n == 0:
            ax.legend(loc="upper right", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
