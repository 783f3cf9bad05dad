"""Robot data recorded by plain LeRobot, read as the dynamics models train on them.

A user's own robot, logged with LeRobot's recorder rather than the toolkit's, gives a
LeRobot v3.0 dataset without FABCO's sidecar. :func:`plain_robot_episodes` reads from it,
per episode (:mod:`fabco_pipelines.lerobot_features` checks the features):

- the **tool pose** (m, rad) from ``pose_key`` (default ``observation.state``), or from the
  Panda's seven joint positions ``joint_positions`` (rad) by forward kinematics (arm tasks);
- the **commanded twist** of the tool (m/s, rad/s) from ``twist_key`` (default ``action``):
  the command issued at each frame, whose result is the next frame's pose.

The models learn at the task's control rate (``render_fps``, 20 Hz). A source at that rate
is read as it is. A faster one is resampled per episode: the pose is interpolated linearly
in time (angles unwrapped) at ``t_k = k / rate``, and the command over ``[t_k, t_k+1)`` is
the time average of the source's commands, each held until the next frame. A slower source
is refused: the motion between its frames is unknown. Poses go through the unit checks of
every pose entering the toolkit (:func:`fabco_envs.pose_checks.pose_unit_problems`); a
twist must be finite and below :data:`fabco_envs.pose_checks.MAX_SPEED`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

from fabco_demonstrators.pose_sources import resample_poses
from fabco_envs.pose_checks import MAX_SPEED, pose_unit_problems
from fabco_envs.robot_episodes import RobotEpisode
from fabco_envs.tasks import TaskSpec
from fabco_pipelines.lerobot_features import (
    FeatureError,
    episode_spans,
    pose_reader,
    read_columns,
    twist_reader,
)

DEFAULT_POSE_KEY = "observation.state"
DEFAULT_TWIST_KEY = "action"


def plain_robot_episodes(
    root: str | Path,
    spec: TaskSpec,
    *,
    pose_key: str | None = None,
    joint_positions: str | None = None,
    twist_key: str = DEFAULT_TWIST_KEY,
) -> list[RobotEpisode]:
    """The episodes of the plain LeRobot dataset at ``root`` as robot data of task ``spec``
    (poses (T, 6) in m/rad, commanded twists (T, 6) in m/s, rad/s, at the task's rate).

    ``pose_key`` defaults to ``observation.state`` unless ``joint_positions`` names the
    pose's source. Raises :class:`~fabco_pipelines.lerobot_features.FeatureError` naming the
    feature, the episode or the rate when the data cannot be read so.
    """
    root = Path(root)
    if pose_key is None and joint_positions is None:
        pose_key = DEFAULT_POSE_KEY
    try:
        meta = LeRobotDatasetMetadata(root.name, root=root)
    except (FileNotFoundError, NotADirectoryError, ValueError, KeyError) as err:
        raise FeatureError(f"{root} is not a LeRobot v3.0 dataset ({err})") from None
    rate = float(spec.env_class.metadata["render_fps"])
    fps = float(meta.fps)
    if fps < rate - 1e-9:
        raise FeatureError(
            f"{root} is at {fps:g} Hz, below {spec.env_id}'s control rate of {rate:g} Hz: the "
            "motion between its frames is unknown"
        )
    read_pose = pose_reader(meta.features, spec, pose_key, joint_positions)
    read_twist = twist_reader(meta.features, twist_key)
    key = pose_key if pose_key is not None else joint_positions
    table = read_columns(root, [key, twist_key])
    order = np.lexsort((table["frame_index"], table["episode_index"]))
    episodes = []
    for index, rows in episode_spans(table["episode_index"][order]).items():
        at = order[rows]
        poses, twists = read_pose(table[key][at]), read_twist(table[twist_key][at])
        if problems := pose_unit_problems(poses, fps):
            raise FeatureError(f"{key}, episode {index}: " + "; ".join(problems))
        if problem := _twist_problem(twists):
            raise FeatureError(f"{twist_key}, episode {index}: {problem}")
        if abs(fps - rate) > 1e-9:
            poses, twists = _resample(poses, twists, fps, rate)
        if len(poses) < 2:
            raise FeatureError(f"episode {index} is shorter than two steps at {rate:g} Hz")
        episodes.append(RobotEpisode(poses, twists))
    if not episodes:
        raise FeatureError(f"{root} has no episodes")
    return episodes


def _twist_problem(twists: np.ndarray) -> str | None:
    """Why ``twists`` (T, 6) are not plausible commands in m/s and rad/s, or None."""
    if not np.all(np.isfinite(twists)):
        return "a NaN or infinite command"
    parts = ((slice(0, 3), MAX_SPEED[0], "m/s"), (slice(3, 6), MAX_SPEED[1], "rad/s"))
    for part, limit, unit in parts:
        fastest = float(np.linalg.norm(twists[:, part], axis=1).max())
        if fastest > limit:
            return (
                f"a command of {fastest:g} {unit}, faster than any robot moves "
                f"({limit:g} {unit}; in mm/s or deg/s?)"
            )
    return None


def _resample(
    poses: np.ndarray, twists: np.ndarray, fps: float, rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """One episode at ``fps`` (T frames) at ``rate`` < ``fps``: poses interpolated at
    ``k / rate`` (:func:`fabco_demonstrators.pose_sources.resample_poses`), each command the
    average of the source's (held between frames) over its control period."""
    source_t = np.arange(len(poses)) / fps
    resampled = resample_poses(source_t, poses, rate)
    steps = np.arange(len(resampled)) / rate
    # The integral of the held commands is piecewise linear in time, through these knots.
    knots = np.append(source_t, source_t[-1] + 1.0 / fps)
    integral = np.vstack([np.zeros(6), np.cumsum(twists / fps, axis=0)])
    ends = np.minimum(steps + 1.0 / rate, knots[-1])
    commanded = np.stack(
        [
            (np.interp(ends, knots, integral[:, d]) - np.interp(steps, knots, integral[:, d]))
            / (ends - steps)
            for d in range(6)
        ],
        axis=1,
    )
    return resampled, commanded
