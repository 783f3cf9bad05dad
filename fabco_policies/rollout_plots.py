"""Figures of robot rollouts: executed tip paths in the task scene (x-z and x-y views).

Like the paper's robot-motion figures: the workspace box (dashed), the scene's objects and
drawn curve (:func:`fabco_envs.scene.draw_scene`), the demonstrated paths (thin, grey) and
the executed paths (green: success, red: failure). Matplotlib ``Figure`` objects
with the Agg canvas only (no pyplot, no display).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fabco_envs.scene import draw_scene
from fabco_envs.tasks import TaskSpec


def plot_rollouts(
    spec: TaskSpec,
    paths: list[np.ndarray],
    successes: list[bool],
    path: str | Path,
    *,
    references: list[np.ndarray] | None = None,
    title: str | None = None,
) -> Path:
    """Save the executed tip ``paths`` (each (T, 3), m) in the task's scene as a two-view PNG.

    ``successes`` colours each path; ``references`` are demonstrated paths ((N, 3), m).
    """
    if len(paths) != len(successes):
        raise ValueError(f"{len(paths)} paths but {len(successes)} success flags")
    fig = Figure(figsize=(5.5 * len(spec.figure_views), 4.5), dpi=100)
    FigureCanvasAgg(fig)
    for n, axes in enumerate(spec.figure_views):
        xa, ya = ("xyz"[axes[0]], "xyz"[axes[1]])
        ax = fig.add_subplot(1, len(spec.figure_views), n + 1)
        draw_scene(ax, spec, axes)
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
