"""The tool pose and the commanded twist, read from the features of any LeRobot v3.0 dataset.

A dataset recorded by plain LeRobot names its features as its recorder did. These readers
take the one the user names and check it before anything is read:

- a **tool pose**: a feature of shape (6,) in the order of
  :data:`~fabco_datasets.schema.POSE_NAMES` (x, y, z in m, roll, pitch, yaw in rad, scipy
  ``xyz`` Euler angles), or a vector whose ``names`` hold those six (taken by name); or the
  Panda's seven arm joint positions (rad), turned into the tool pose by forward kinematics
  through the arm model of an arm task (:class:`~fabco_feasibility.arm_kinematics.ArmKinematics`);
- a **commanded twist**: shape (6,) in the order of :data:`~fabco_datasets.schema.TWIST_NAMES`
  (vx, vy, vz in m/s, wx, wy, wz in rad/s), or a vector whose names hold those six.

The readers raise :class:`FeatureError` (a ``ValueError``) naming the feature and what is
wrong with it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from fabco_datasets.schema import DATA_DIR, POSE_NAMES, TWIST_NAMES
from fabco_envs.arm import ARM_JOINTS
from fabco_envs.robot_identity import is_arm_task
from fabco_envs.tasks import TaskSpec
from fabco_feasibility.arm_chain import matrix_eulers
from fabco_feasibility.arm_kinematics import ArmKinematics

Reader = Callable[[np.ndarray], np.ndarray]
"""(N, n) values of a feature -> (N, 6) poses or twists."""


class FeatureError(ValueError):
    """A feature is missing or does not hold what it was named for."""


def _spec(features: dict, key: str) -> tuple[tuple[int, ...], list[str] | None]:
    """The shape and component names of ``features[key]``, or :class:`FeatureError`."""
    if key not in features:
        numeric = sorted(k for k, f in features.items() if f["dtype"].startswith("float"))
        raise FeatureError(f"the dataset has no feature {key!r}; its float features: {numeric}")
    spec = features[key]
    names = spec.get("names")
    if isinstance(names, dict):  # lerobot allows {"motors": [...]}
        names = next(iter(names.values()), None)
    return tuple(spec["shape"]), names


def _six(features: dict, key: str, wanted: list[str], what: str) -> Reader:
    """A reader of the six components ``wanted`` of ``features[key]``: all of it when it is
    (6,) in that order, or the named ones of a longer vector."""
    shape, names = _spec(features, key)
    if names and all(n in names for n in wanted) and len(shape) == 1:
        columns = [names.index(n) for n in wanted]
        return lambda values: values[:, columns]
    if shape != (6,):
        raise FeatureError(
            f"{key} has shape {list(shape)}; {what} is 6 numbers {wanted}, or a vector whose "
            "names hold those six"
        )
    if names and list(names) != wanted:
        raise FeatureError(f"{key} names its components {list(names)}; {what} is {wanted}")
    return lambda values: values


def pose_reader(
    features: dict, spec: TaskSpec, pose_key: str | None, joint_positions: str | None
) -> Reader:
    """A reader of the tool pose (m, rad) of task ``spec``: from the feature ``pose_key``, or
    by forward kinematics from the Panda's joint positions in ``joint_positions`` (an arm
    task only). Exactly one of the two is given."""
    if (pose_key is None) == (joint_positions is None):
        raise FeatureError("name the tool pose: exactly one of --pose-key or --joint-positions")
    if pose_key is not None:
        return _six(features, pose_key, POSE_NAMES, "a tool pose (m, rad)")
    shape, _ = _spec(features, joint_positions)
    if not is_arm_task(spec):
        raise FeatureError(
            f"--joint-positions needs an arm task (v1); {spec.env_id} is the floating tool point's"
        )
    if shape != (len(ARM_JOINTS),):
        raise FeatureError(
            f"{joint_positions} has shape {list(shape)}; the Panda's arm has {len(ARM_JOINTS)} "
            "joint positions (rad)"
        )
    kinematics = ArmKinematics(spec)

    def forward(values: np.ndarray) -> np.ndarray:
        chain = kinematics.forward_kinematics(values)
        return np.concatenate([chain.position, matrix_eulers(chain.rotation)], axis=1)

    return forward


def twist_reader(features: dict, key: str) -> Reader:
    """A reader of the commanded tool twist (m/s, rad/s) in the feature ``key``."""
    return _six(features, key, TWIST_NAMES, "a commanded twist (m/s, rad/s)")


def read_columns(root: Path, keys: list[str]) -> dict[str, np.ndarray]:
    """``keys`` (as (N, n) float64), ``episode_index`` and ``frame_index`` of every row of
    the dataset at ``root``, in the order of its data files (the order LeRobot's
    ``add_features`` assigns new values in)."""
    columns = [*dict.fromkeys(keys), "episode_index", "frame_index"]
    parts = [pq.read_table(p, columns=columns)
             for p in sorted((root / DATA_DIR).glob("*/*.parquet"))]  # fmt: skip
    if not parts:
        raise FeatureError(f"{root}/{DATA_DIR}: no parquet files")
    table: dict[str, np.ndarray] = {}
    for key in dict.fromkeys(keys):
        values = np.concatenate([np.asarray(t[key].to_pylist(), dtype=np.float64) for t in parts])
        table[key] = values.reshape(len(values), -1)
    for key in ("episode_index", "frame_index"):
        table[key] = np.concatenate([t[key].to_numpy() for t in parts])
    return table


def episode_spans(episodes: np.ndarray) -> dict[int, slice]:
    """Episode index -> its rows in ``episodes`` (sorted)."""
    starts = np.flatnonzero(np.r_[True, episodes[1:] != episodes[:-1]])
    ends = np.r_[starts[1:], len(episodes)]
    return {int(episodes[s]): slice(int(s), int(e)) for s, e in zip(starts, ends, strict=True)}
