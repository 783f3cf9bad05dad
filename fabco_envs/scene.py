"""The task scene in figures: the workspace box and the scene's objects, read from the
compiled MJCF (never retyped), drawn on matplotlib axes in a plane of two world axes."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Rectangle

from fabco_envs.task_env import ASSETS
from fabco_envs.tasks import TaskSpec


@dataclass(frozen=True)
class SceneBox:
    """An axis-aligned box of the scene: ``centre`` and ``half`` sizes (3,) in m, the
    model's ``rgba`` and the ``name`` of the body or geom it belongs to."""

    name: str
    centre: np.ndarray
    half: np.ndarray
    rgba: np.ndarray


@cache
def scene_boxes(spec: TaskSpec) -> tuple[SceneBox, ...]:
    """The box geoms of ``spec.scene_objects`` (bodies or geoms) in the compiled scene, as
    world-frame axis-aligned bounding boxes."""
    scene = spec.env_class.scene_file
    model = mujoco.MjModel.from_xml_path(str(ASSETS / scene))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    boxes = []
    for name in spec.scene_objects:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body >= 0:
            first = model.body_geomadr[body]
            geoms = range(first, first + model.body_geomnum[body])
        else:
            geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if geom < 0:
                raise ValueError(f"{spec.env_id}: no body or geom {name!r} in {scene}")
            geoms = range(geom, geom + 1)
        for g in geoms:
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
                continue
            rotation = data.geom_xmat[g].reshape(3, 3)
            half = np.abs(rotation) @ model.geom_size[g]
            boxes.append(SceneBox(name, data.geom_xpos[g].copy(), half, model.geom_rgba[g].copy()))
    return tuple(boxes)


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


def draw_scene(ax: Axes, spec: TaskSpec, axes: tuple[int, int]) -> None:
    """Draw the workspace, the scene's objects and its drawn curve on ``ax`` in the plane
    of ``axes``; each object is labelled once in the legend."""
    ax.add_patch(workspace_patch(*spec.workspace, axes))
    a, b = axes
    labelled: set[str] = set()
    for box in scene_boxes(spec):
        ax.add_patch(
            Rectangle(
                (box.centre[a] - box.half[a], box.centre[b] - box.half[b]),
                2 * box.half[a],
                2 * box.half[b],
                color=tuple(box.rgba[:3]),
                alpha=0.6,
                label=None if box.name in labelled else box.name.replace("_", " "),
            )
        )
        labelled.add(box.name)
    if spec.scene_curve is not None:
        curve = spec.scene_curve()
        ax.plot(curve[:, a], curve[:, b], color="tab:blue", lw=1, ls=":", label="drawn curve")
