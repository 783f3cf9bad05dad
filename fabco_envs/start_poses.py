"""Start poses of demonstrations and rollouts: drawn from a task's start region, checked
against the reach of a person and of the robot, and read from and written to small files.

A start pose is ``[x, y, z, roll, pitch, yaw]`` (m, rad) of the peg tip. A person can start
inside the task workspace; the robot can start where its env accepts
``reset(options={"initial_pose": pose})`` in robot mode (the v0 robot's reachable box, the
arm's inverse kinematics), so :func:`check_start_poses` asks the env itself.

Files (:func:`write_start_poses`, :func:`read_start_poses`): JSON
``{"task": ENV_ID, "start_poses": [[x, y, z, roll, pitch, yaw], ...], ...}`` (other keys are
kept for the reader, e.g. the predicted failures) or CSV with a header whose first six
columns are ``x,y,z,roll,pitch,yaw`` (further columns are ignored).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from fabco_envs.pose_checks import pose_range_problems
from fabco_envs.tasks import TaskSpec, current_task_id, task_spec

POSE_COLUMNS = ("x", "y", "z", "roll", "pitch", "yaw")
FORMATS = (".json", ".csv")


def sample_start_poses(env_id: TaskSpec | str, n: int, seed: int = 0) -> np.ndarray:
    """``n`` start poses (n, 6): tip positions uniform in the task's start region
    (:attr:`fabco_envs.TaskSpec.start_box`), the initial pose's orientation."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    spec = task_spec(env_id)
    low, high = spec.start_box
    rng = np.random.default_rng(seed)
    poses = np.tile(np.asarray(spec.env_class.initial_pose, dtype=float), (n, 1))
    poses[:, :3] = rng.uniform(low, high, size=(n, 3))
    return poses


def check_start_poses(
    env_id: TaskSpec | str, poses: ArrayLike, what: str = "start poses"
) -> np.ndarray:
    """``poses`` as a float array (N, 6) once every one is inside a person's and the
    robot's reach in ``env_id``; raises ``ValueError`` naming the first that is not.

    A person's reach is the task workspace; the robot's is whatever its env accepts as a
    robot-mode ``initial_pose``.
    """
    try:
        array = np.asarray(poses, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what} must be numbers: {err}") from err
    if array.ndim != 2 or array.shape[1] != 6 or len(array) == 0:
        raise ValueError(f"{what} must have shape (N, 6) with N >= 1, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(
            f"{what}: pose {int(np.flatnonzero(~np.isfinite(array).all(1))[0])} holds NaN or inf"
        )
    if problems := pose_range_problems(array):
        raise ValueError(f"{what}: " + "; ".join(problems))
    spec = task_spec(env_id)
    low, high = spec.workspace
    outside = np.flatnonzero(np.any((array[:, :3] < low) | (array[:, :3] > high), axis=1))
    if outside.size:
        i = int(outside[0])
        raise ValueError(
            f"{what}: pose {i} at {_position(array[i])} is outside {spec.env_id}'s workspace "
            f"{_position(low)}…{_position(high)}, out of a person's reach "
            f"({outside.size} of {len(array)} outside)"
        )
    env = gym.make(spec.env_id, mode="robot")
    try:
        for i, pose in enumerate(array):
            try:
                env.reset(options={"initial_pose": pose})
            except ValueError as err:
                raise ValueError(f"{what}: pose {i} is out of the robot's reach: {err}") from err
    finally:
        env.close()
    return array


def write_start_poses(
    path: str | Path,
    env_id: str,
    poses: ArrayLike,
    columns: Mapping[str, Sequence[Any]] | None = None,
) -> Path:
    """Write ``poses`` (N, 6) of ``env_id`` to ``path`` (``.json`` or ``.csv``) with extra
    per-pose ``columns`` (N values each, e.g. the predicted failure); returns the path."""
    path = Path(path)
    if path.suffix not in FORMATS:
        raise ValueError(f"{path}: start poses are written as {' or '.join(FORMATS)}")
    array = np.asarray(poses, dtype=float).reshape(-1, 6)
    columns = dict(columns or {})
    for name, values in columns.items():
        if len(values) != len(array):
            raise ValueError(f"column {name!r} has {len(values)} values for {len(array)} poses")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".json":
        document = {"task": env_id, "start_poses": array.tolist(), **columns}
        path.write_text(json.dumps(document, indent=2))
        return path
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*POSE_COLUMNS, *columns])
        for i, pose in enumerate(array):
            writer.writerow([*(f"{v:.6f}" for v in pose), *(columns[c][i] for c in columns)])
    return path


def read_start_poses(path: str | Path, env_id: str) -> np.ndarray:
    """The start poses (N, 6) in the file at ``path`` for ``env_id``, checked by
    :func:`check_start_poses`. Raises ``FileNotFoundError`` for a missing file and
    ``ValueError`` for a file of another task, an unknown format or bad poses, naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such start-pose file")
    if path.suffix == ".json":
        try:
            document = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not valid JSON ({err})") from err
        if not isinstance(document, dict) or "start_poses" not in document:
            raise ValueError(f"{path}: expected an object with 'task' and 'start_poses'")
        task = document.get("task")
        if isinstance(task, str):
            task = current_task_id(task, stacklevel=3)
        if task is not None and task != env_id:
            raise ValueError(f"{path}: start poses for {task!r}, not {env_id!r}")
        poses = document["start_poses"]
    elif path.suffix == ".csv":
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
        if not rows or tuple(c.strip() for c in rows[0][:6]) != POSE_COLUMNS:
            raise ValueError(f"{path}: the header must start with {','.join(POSE_COLUMNS)}")
        try:
            poses = [[float(v) for v in row[:6]] for row in rows[1:] if row]
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from err
    else:
        raise ValueError(f"{path}: start poses are read from {' or '.join(FORMATS)} files")
    return check_start_poses(env_id, poses, what=str(path))


def _position(values: ArrayLike) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in np.asarray(values)[:3]) + ") m"
