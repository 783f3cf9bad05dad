"""The trainer's default labels, written as a dataset for LeRobot's own trainers
(``fabco-dataset training-labels``).

``train.py policy`` does not learn a demonstration dataset's ``action`` column (the IDM's
label) by default: it learns, on each demonstration's smoothed poses retimed to the robot's
speed limits, the commands that trace them (``labels="commands"``,
:func:`fabco_policies.training.command_labels`), each retimed pose weighted as the
demonstrated step it comes from. ``lerobot-train`` learns whatever ``observation.state`` and
``action`` a dataset holds, so :func:`write_training_labels` writes those labels into a
**new** dataset of kind ``labels`` (:data:`fabco_datasets.schema.LABELS_FEATURES`): per
frame the retimed pose, the task's target, the command, the weight and
``fabco.source_frame`` (the demonstration's frame it lies at, fractional). Each episode's
sidecar entry is its demonstration's, plus ``source`` (the dataset's folder and the episode
index). The source is never modified.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fabco_datasets.episodes import read_sidecar
from fabco_datasets.schema import SOURCE_FRAME
from fabco_datasets.validation import load_valid_episodes
from fabco_datasets.writer import FabcoDatasetWriter
from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import task_spec
from fabco_policies.training import command_labels


@dataclass(frozen=True)
class TrainingLabels:
    """What :func:`write_training_labels` wrote: the new dataset's ``root`` and, per
    episode, the demonstration's frames and the retimed ones."""

    root: Path
    frames: dict[int, tuple[int, int]]


def write_training_labels(
    root: str | Path, output_root: str | Path, *, repo_id: str | None = None
) -> TrainingLabels:
    """Write the default labels of the demonstration dataset at ``root`` into a new dataset
    at ``output_root`` (which must not exist); written beside it and renamed into place, so a
    failure leaves nothing there.

    Raises ``ValueError`` (before anything is written) when ``output_root`` exists or
    ``root`` is not a valid FABCO demonstration dataset.
    """
    root, output_root = Path(root), Path(output_root)
    if output_root.exists():
        raise ValueError(f"--output-root {output_root} exists; the labels need a new folder")
    episodes = load_valid_episodes(root, required=("observation.state", "weight"))
    sidecar = read_sidecar(root)
    if sidecar.get("kind") != "demonstrations":
        raise ValueError(
            f"{root} is not a demonstration dataset (sidecar kind {sidecar.get('kind')!r})"
        )
    spec = task_spec(sidecar["task"])
    limits = RobotLimits.from_dict(sidecar["robot_limits"])
    fps = float(sidecar["fps"])
    target = np.asarray(spec.env_class.target, dtype=np.float32)
    batch, frames = [], {}
    for episode in episodes:
        index = episode["episode_index"]
        poses = episode["observation.state"].astype(np.float64)
        states, actions, weights, source = command_labels(
            poses, episode["weight"], spec, limits, fps
        )
        arrays = {
            "observation.state": states,
            "observation.environment_state": np.broadcast_to(target, (len(states), 3)),
            "action": actions,
            "weight": weights,
            SOURCE_FRAME: source,
        }
        entry = sidecar["episodes"][str(index)] | {"source": {"root": str(root), "episode": index}}
        batch.append((arrays, spec.text, entry))
        frames[index] = (len(poses), len(states))
    output_root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=output_root.parent, prefix=f".{output_root.name}.labels-"))
    try:
        with FabcoDatasetWriter.open(
            tmp / "dataset",
            repo_id or output_root.name,
            "labels",
            task=spec.env_id,
            robot_limits=limits,
            fps=round(fps),
        ) as writer:
            writer.write_episodes(batch)
        (tmp / "dataset").rename(output_root)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return TrainingLabels(output_root, frames)
