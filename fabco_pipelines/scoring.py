"""Score a LeRobot dataset made elsewhere for a robot's feasibility (``fabco-dataset score``).

A dataset recorded by plain LeRobot (teleoperation, a hand-held interface, another lab's Hub
repo) has poses or joint positions but no FABCO scores. :func:`score_dataset` reads the tool
pose of every frame, from a feature that holds it (``pose_key``: ``[x, y, z, roll, pitch,
yaw]`` in m and rad, checked as :mod:`fabco_envs.pose_checks` checks poses) or by forward
kinematics from the Panda's seven joint positions (``joint_positions``, rad, through the
arm model of the dynamics models' task), scores it with trained dynamics models, and writes
a **new** dataset with LeRobot's own ``dataset_tools.add_features``: every feature, video
and episode of the source as it was, plus :data:`fabco_datasets.schema.SCORED_FEATURES`
(the scored tool pose ``fabco.tool_pose``, ``feasibility`` f_t, ``feasibility.pose``
f_{t,d}, ``weight`` w_t and ``haptic.pwm`` s_PWM), each episode's record ``fabco.episode``
(:mod:`fabco_datasets.episode_records`) and the sidecar ``meta/fabco.json`` (kind ``"scored"``).

The models score poses at their own rate (``models.fps``, 20 Hz). A source at a higher rate
is resampled to it per episode (linear in time; angles unwrapped first), scored there, and
f_{t,d} is interpolated back to the source's frames; f_t is then aggregated from it as the
estimator does (min or mean), and w_t and s_PWM follow from f_t with the episode-weight run
length ``gamma`` scaled to the source's rate (``round(gamma * fps / models.fps)`` frames), so
every label relation ``fabco-dataset validate`` checks holds at the source's frames. A
source slower than the models is refused: scoring it would invent the motion between its
frames.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.dataset_tools import add_features

from fabco_datasets.episode_records import episode_record
from fabco_datasets.schema import (
    EPISODE_RECORD,
    EPISODE_RECORD_FEATURE,
    SCORED_FEATURES,
    SIDECAR_FORMAT_VERSION,
    SIDECAR_PATH,
    TOOL_POSE,
)
from fabco_demonstrators.pose_sources import DEFAULT_CAPTURE_NOISE, resample_poses
from fabco_dynamics.models import DynamicsModels
from fabco_envs.pose_checks import pose_unit_problems
from fabco_feasibility.scores import (
    DEFAULT_GAMMA,
    DEFAULT_KAPPA,
    DEFAULT_TAU,
    haptic_pwm,
    overall_feasibility,
    training_weights,
)
from fabco_hub.models import load_model
from fabco_pipelines.lerobot_features import FeatureError, episode_spans, pose_reader, read_columns

SCORED_KIND = "scored"


@dataclass(frozen=True)
class ScoreConfig:
    """How a dataset is scored; ``fabco-dataset score`` reads its flags and defaults here."""

    kappa: float = field(default=DEFAULT_KAPPA, metadata={"help": "step-weight threshold on f_t"})
    gamma: int = field(
        default=DEFAULT_GAMMA,
        metadata={"help": "episode-weight run length (steps at the models' rate)"},
    )
    tau: float = field(default=DEFAULT_TAU, metadata={"help": "haptic threshold on 1 - f_t"})
    pose_noise: float = field(
        default=DEFAULT_CAPTURE_NOISE,
        metadata={"help": "std (m) of the position noise of the source's poses"},
    )


class ScoringError(ValueError):
    """The source cannot be scored as asked (the message names what is wrong)."""


@dataclass(frozen=True)
class ScoredDataset:
    """What :func:`score_dataset` wrote: the new dataset's ``root``, the source's ``fps`` and
    the models' (``scored_at_fps``; they differ when the source was resampled), and per
    episode index its mean f_t and its share of steps with weight 0."""

    root: Path
    fps: float
    scored_at_fps: float
    mean_f: dict[int, float]
    weight_zero_share: dict[int, float]

    @property
    def resampled(self) -> bool:
        """Whether the source's poses were resampled to the models' rate to be scored."""
        return abs(self.fps - self.scored_at_fps) > 1e-9


def score_dataset(
    source: str | Path,
    dynamics: str | Path,
    output_root: str | Path,
    *,
    pose_key: str | None = None,
    joint_positions: str | None = None,
    repo_id: str | None = None,
    config: ScoreConfig = ScoreConfig(),
) -> ScoredDataset:
    """Write the scored copy of the LeRobot dataset at ``source`` to ``output_root``.

    Args:
        source: the root folder of a LeRobot v3.0 dataset (never modified).
        dynamics: the folder (or Hub repo id) of trained dynamics models of the robot.
        output_root: the new dataset's folder; must not exist.
        pose_key: a feature holding the tool pose: shape (6,) in the order of
            :data:`~fabco_datasets.schema.POSE_NAMES`, or any shape whose ``names`` hold
            those six (taken by name).
        joint_positions: a feature holding the Panda's seven arm joint positions (rad);
            the dynamics models must be of an arm task. Exactly one of the two.
        repo_id: the new dataset's name (default: the output folder's name).
        config: thresholds and the source's pose noise (:class:`ScoreConfig`).

    Returns what was written (:class:`ScoredDataset`). Raises :class:`ScoringError`
    (before anything is written) when the source cannot be scored so: a missing or
    misshapen feature, poses in implausible units, a rate below the models', an existing
    output root, a source that already has scores.
    """
    source, output_root = Path(source), Path(output_root)
    if (pose_key is None) == (joint_positions is None):
        raise ScoringError("name the tool pose: exactly one of --pose-key or --joint-positions")
    if output_root.exists():
        raise ScoringError(f"--output-root {output_root} exists; the scored copy needs a new one")
    try:
        meta = LeRobotDatasetMetadata(source.name, root=source)
    except (FileNotFoundError, NotADirectoryError, ValueError, KeyError) as err:
        raise ScoringError(f"{source} is not a LeRobot v3.0 dataset ({err})") from None
    if already := [k for k in (*SCORED_FEATURES, EPISODE_RECORD) if k in meta.features]:
        raise ScoringError(
            f"{source} already has {', '.join(already)}: it is scored, or a FABCO dataset"
        )
    models = load_model(DynamicsModels, str(dynamics)).at_pose_noise(config.pose_noise)
    fps = float(meta.fps)
    if fps < models.fps - 1e-9:
        raise ScoringError(
            f"{source} is at {fps:g} Hz, below the dynamics models' {models.fps:g} Hz: "
            "scoring it would invent the motion between its frames"
        )
    key = pose_key if pose_key is not None else joint_positions
    assert key is not None
    try:
        read = pose_reader(meta.features, models.spec, pose_key, joint_positions)
        table = read_columns(source, [key])
    except FeatureError as err:
        raise ScoringError(str(err)) from None
    episodes = table["episode_index"]
    poses = read(table[key])
    order = np.lexsort((table["frame_index"], episodes))
    spans = episode_spans(episodes[order])
    for index, rows in spans.items():
        episode_poses = poses[order[rows]]
        if problems := pose_unit_problems(episode_poses, fps):
            raise ScoringError(f"{key}, episode {index}: " + "; ".join(problems))
    gamma = max(1, round(config.gamma * fps / models.fps))
    scores = {name: np.zeros((len(poses), *spec["shape"]), dtype=np.float32)
              for name, spec in SCORED_FEATURES.items()}  # fmt: skip
    entries: dict[str, dict[str, Any]] = {}
    for index, rows in spans.items():
        at = order[rows]
        f_td = _episode_scores(models, poses[at], fps)
        f_t = overall_feasibility(f_td, models.aggregation)
        scores[TOOL_POSE][at] = poses[at]
        scores["feasibility.pose"][at] = f_td
        scores["feasibility"][at, 0] = f_t
        scores["weight"][at, 0] = training_weights(f_t, config.kappa, gamma)
        scores["haptic.pwm"][at, 0] = haptic_pwm(f_t, config.tau)
        entries[str(index)] = {
            "kappa": config.kappa,
            "gamma": gamma,
            "tau": config.tau,
            "sigma_f": models.sigma_f.tolist(),
            "aggregation": models.aggregation,
            "estimator": models.estimator,
            "dynamics": str(dynamics),
            "pose_noise": config.pose_noise,
        }
    sidecar = {
        "format_version": SIDECAR_FORMAT_VERSION,
        "kind": SCORED_KIND,
        "task": models.task,
        "fps": meta.fps,
        "robot_limits": models.robot_limits.to_dict(),
        "source": {"root": str(source), "repo_id": meta.repo_id},
        "tool_pose": {"pose_key": pose_key} if pose_key else {"joint_positions": joint_positions},
        "scored_at_fps": models.fps,
        "episodes": entries,
    }
    dataset_fields = {key: value for key, value in sidecar.items() if key != "episodes"}
    records = np.empty(len(poses), dtype=object)
    for index, rows in spans.items():
        records[order[rows]] = episode_record(dataset_fields, entries[str(index)])
    _write_scored(source, output_root, repo_id or output_root.name, scores, records, sidecar)
    return ScoredDataset(
        output_root,
        fps,
        models.fps,
        {i: float(scores["feasibility"][order[rows], 0].mean()) for i, rows in spans.items()},
        {i: float(np.mean(scores["weight"][order[rows], 0] == 0)) for i, rows in spans.items()},
    )


def _episode_scores(models: DynamicsModels, poses: np.ndarray, fps: float) -> np.ndarray:
    """f_{t,d} (T, 6) of one episode's poses (T, 6) at ``fps``: scored at the models' rate,
    interpolated back to the episode's frames."""
    if abs(fps - models.fps) < 1e-9:
        return models.feasibility(poses).f_td
    t = np.arange(len(poses)) / fps
    resampled = resample_poses(t, poses, models.fps)
    steps = np.arange(len(resampled)) / models.fps
    f_td = models.feasibility(resampled).f_td
    back = np.stack([np.interp(t, steps, f_td[:, d]) for d in range(6)], axis=1)
    return np.clip(back, 0.0, 1.0)


def _write_scored(source: Path, output_root: Path, repo_id: str, scores: dict[str, np.ndarray],
                  records: np.ndarray, sidecar: dict) -> None:  # fmt: skip
    """``add_features`` into a folder beside ``output_root``, the sidecar, then one rename:
    a failure leaves nothing at ``output_root``."""
    output_root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=output_root.parent, prefix=f".{output_root.name}.scoring-"))
    try:
        # Nothing is decoded here; naming pyav spares lerobot's probe of torchcodec.
        dataset = LeRobotDataset(source.name, root=source, video_backend="pyav")
        features = {name: (scores[name], SCORED_FEATURES[name]) for name in SCORED_FEATURES}
        features[EPISODE_RECORD] = (records, EPISODE_RECORD_FEATURE)
        add_features(dataset, features, output_dir=tmp / "dataset", repo_id=repo_id)
        (tmp / "dataset" / SIDECAR_PATH).write_text(json.dumps(sidecar, indent=2))
        os.replace(tmp / "dataset", output_root)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
