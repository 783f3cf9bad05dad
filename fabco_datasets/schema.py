"""The LeRobot v3.0 feature schema of FABCO datasets, and the sidecar that travels with them.

Three kinds of dataset:

- *robot data* (``ROBOT_FEATURES``): the robot tracking random reference trajectories, with
  the commanded twist as ``action``; used to train the dynamics models.
- *demonstrations* (``DEMO_FEATURES``): poses of the demonstration interface, labelled with
  IDM actions, feasibility, training weights and the haptic signal.
- *scored* (``SCORED_FEATURES``): a LeRobot dataset made elsewhere, with every feature it had,
  plus the tool pose that was scored and the scores (``fabco-dataset score``).
- *labels* (``LABELS_FEATURES``): what the policy trainer learns by default from a
  demonstration dataset, the retimed poses and the commands that trace them
  (``fabco-dataset training-labels``), for LeRobot's own trainers.

LeRobot adds its five default columns (``DEFAULT_FEATURES``: ``timestamp``, ``frame_index``,
``episode_index``, ``index``, ``task_index``) to each. Per-episode facts that LeRobot has no
column for live in the sidecar ``meta/fabco.json`` (see ``SIDECAR_PATH``), and again in the
string column ``fabco.episode`` (``EPISODE_RECORD``): LeRobot's own editing tools carry a
column, not the sidecar (:mod:`fabco_datasets.episode_records`). The folder layout's
paths (``INFO_PATH`` ...) and the default columns are lerobot's own constants, imported here.

``observation.environment_state`` is the task's target position in the world frame (m): the
mouth of the goal vial (peg insertion) or the centre of the drawn circle (circle tracing).
It is constant within a task; it exists because lerobot's ACT needs an image or an
environment state beside ``observation.state``.
"""

from __future__ import annotations

from lerobot.datasets.utils import DATA_DIR, DEFAULT_TASKS_PATH, EPISODES_DIR, INFO_PATH, STATS_PATH
from lerobot.utils.constants import DEFAULT_FEATURES

__all__ = [
    "DATA_DIR",
    "DEFAULT_COLUMNS",
    "DEFAULT_FEATURES",
    "DEFAULT_TASKS_PATH",
    "DEMO_FEATURES",
    "EPISODES_DIR",
    "EPISODE_RECORD",
    "EPISODE_RECORD_FEATURE",
    "INFO_PATH",
    "LABELS_FEATURES",
    "LABEL_COLUMNS",
    "POSE_NAMES",
    "ROBOT_FEATURES",
    "SCHEMAS",
    "SCORED_FEATURES",
    "SCORE_COLUMNS",
    "SIDECAR_FORMAT_VERSION",
    "SIDECAR_PATH",
    "SOURCE_FRAME",
    "STATS_PATH",
    "TARGET_NAMES",
    "TOOL_POSE",
    "TWIST_NAMES",
]

DEFAULT_COLUMNS = tuple(DEFAULT_FEATURES)
"""LeRobot's default columns, present in every LeRobot dataset."""

POSE_NAMES = ["x", "y", "z", "roll", "pitch", "yaw"]
TWIST_NAMES = ["vx", "vy", "vz", "wx", "wy", "wz"]
TARGET_NAMES = ["target_x", "target_y", "target_z"]

SIDECAR_PATH = "meta/fabco.json"
SIDECAR_FORMAT_VERSION = 1

EPISODE_RECORD = "fabco.episode"
"""The column whose every frame holds its episode's FABCO record (JSON text, see
:mod:`fabco_datasets.episode_records`)."""
EPISODE_RECORD_FEATURE: dict = {"dtype": "string", "shape": (1,), "names": None}


def _vec(names: list[str]) -> dict:
    return {"dtype": "float32", "shape": (len(names),), "names": list(names)}


def _scalar() -> dict:
    return {"dtype": "float32", "shape": (1,), "names": None}


ROBOT_FEATURES: dict[str, dict] = {
    "observation.state": _vec(POSE_NAMES),
    "observation.environment_state": _vec(TARGET_NAMES),
    "action": _vec(TWIST_NAMES),
}
"""Robot data: pose (m, rad), task target (m), commanded twist (m/s, rad/s)."""

DEMO_FEATURES: dict[str, dict] = {
    "observation.state": _vec(POSE_NAMES),
    "observation.environment_state": _vec(TARGET_NAMES),
    "action": _vec(TWIST_NAMES),
    "feasibility": _scalar(),
    "feasibility.pose": _vec(POSE_NAMES),
    "weight": _scalar(),
    "haptic.pwm": _scalar(),
}
"""Demonstrations: pose, task target, IDM action, f_t in [0, 1], f_{t,d} in [0, 1] (6),
training weight w_t in {0, 1}, haptic PWM duty s_PWM in [0, 1]."""

SCORE_COLUMNS = ("feasibility", "feasibility.pose", "weight", "haptic.pwm")
"""The feasibility scores of each step: f_t, f_{t,d}, w_t and s_PWM."""
TOOL_POSE = "fabco.tool_pose"
"""The tool pose (m, rad) a scored dataset's scores were computed from."""

SCORED_FEATURES: dict[str, dict] = {
    TOOL_POSE: _vec(POSE_NAMES),
    **{key: DEMO_FEATURES[key] for key in SCORE_COLUMNS},
}
"""What ``fabco-dataset score`` adds to a LeRobot dataset made elsewhere (whose other
features stay as they are): the tool pose it scored, in the task's frame, and the scores."""

SOURCE_FRAME = "fabco.source_frame"
"""The frame of the demonstration a retimed pose lies at (fractional index)."""

LABELS_FEATURES: dict[str, dict] = {
    "observation.state": _vec(POSE_NAMES),
    "observation.environment_state": _vec(TARGET_NAMES),
    "action": _vec(TWIST_NAMES),
    "weight": _scalar(),
    SOURCE_FRAME: _scalar(),
}
"""The trainer's default labels of demonstrations: retimed pose (m, rad), task target (m),
the command that traces the path at the robot's speed (m/s, rad/s), the training weight of
the demonstrated step each pose comes from, and that step's fractional index."""

SCHEMAS: dict[str, dict[str, dict]] = {
    "demonstrations": DEMO_FEATURES,
    "robot": ROBOT_FEATURES,
    "scored": SCORED_FEATURES,
    "labels": LABELS_FEATURES,
}
"""Sidecar ``kind`` -> the feature schema of that kind of dataset (a ``scored`` dataset has
the source's features besides)."""

LABEL_COLUMNS = ("action", "feasibility", "feasibility.pose", "weight", "haptic.pwm")
"""Columns that FABCO labelling adds to demonstration poses."""
