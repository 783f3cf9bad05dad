"""Build small, real FABCO datasets (LeRobot v3.0 + the ``meta/fabco.json`` sidecar) for tests.

Import from a test module (``tests/`` is on ``sys.path`` under pytest; note that
``import tests`` resolves to a package that ``draccus`` installs, so import by module name)::

    from support.dataset_factory import make_fabco_dataset

    root = make_fabco_dataset(tmp_path / "demos")
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np
from lerobot.datasets import LeRobotDataset

from fabco_datasets.schema import (
    DEMO_FEATURES,
    ROBOT_FEATURES,
    SIDECAR_FORMAT_VERSION,
    SIDECAR_PATH,
)
from fabco_envs.tasks import task_spec
from fabco_feasibility.scores import haptic_pwm, training_weights

TASK = "fabco/PegInsertion-v0"
FPS = 20
SIGMA_F = [0.005, 0.005, 0.005, 0.05, 0.05, 0.05]
"""Per-component σ_f of the test sidecar (m for x, y, z; rad for roll, pitch, yaw)."""


def demo_episode_entry(episode: int, dynamics: str = "fabco/test-dynamics") -> dict:
    """The sidecar entry of one demonstration episode (feedback condition, subject, σ_f/κ/γ/τ)."""
    return {
        "condition": "visual",
        "subject": 0,
        "demonstration_index": episode,
        "sigma_f": list(SIGMA_F),
        "kappa": 0.7,
        "gamma": 10,
        "tau": 0.7,
        "aggregation": "min",
        "estimator": "fabco",
        "dynamics": dynamics,
    }


def make_sidecar(
    kind: Literal["demonstrations", "robot"], n_episodes: int, fps: int = FPS, task: str = TASK
) -> dict:
    """A sidecar for episodes ``0 … n_episodes - 1``; robot episodes record their spline seed."""
    if kind == "demonstrations":
        episodes = {str(i): demo_episode_entry(i) for i in range(n_episodes)}
    else:
        episodes = {str(i): {"reference": "random spline", "seed": i} for i in range(n_episodes)}
    return {
        "format_version": SIDECAR_FORMAT_VERSION,
        "kind": kind,
        "task": task,
        "fps": fps,
        "episodes": episodes,
    }


def write_sidecar(root: Path, sidecar: dict) -> None:
    """Write ``sidecar`` to ``root / SIDECAR_PATH``."""
    (root / SIDECAR_PATH).write_text(json.dumps(sidecar, indent=2))


def _frames(
    kind: str, length: int, rng: np.random.Generator, infeasible: bool = False
) -> list[dict]:
    """One episode of plausible frames: a smooth pose path (m, rad) inside the peg task's
    workspace, the task's target, and labels that agree with each other (as
    ``validate_dataset`` checks): f_t = min f_{t,d}, w_t from κ 0.7 and γ 10, s_PWM from τ 0.7.
    ``infeasible``: every step below κ, so every weight is 0."""
    t = np.linspace(0.0, 1.0, length, dtype=np.float32)[:, None]
    env = task_spec(TASK).env_class
    low = np.concatenate([env.workspace_low, [-0.2] * 3])
    high = np.concatenate([env.workspace_high, [0.2] * 3])
    start, goal = rng.uniform(low, high, (2, 6)).astype(np.float32)
    poses = start + (goal - start) * (3 * t**2 - 2 * t**3)
    target = env.target.astype(np.float32)
    pose_f = rng.uniform(0.72, 1.0, (length, 6))
    dips = np.arange(2, length, 3)  # every third step infeasible along one component
    pose_f[dips, rng.integers(0, 6, dips.size)] = rng.uniform(0.5, 0.69, dips.size)
    if infeasible:
        pose_f = np.minimum(pose_f, rng.uniform(0.3, 0.69, (length, 1)))
    pose_f = pose_f.astype(np.float32)
    f = pose_f.min(axis=1)
    weight = training_weights(f, 0.7, 10).astype(np.float32)
    pwm = haptic_pwm(f, 0.7).astype(np.float32)
    frames = []
    for i in range(length):
        frame = {
            "observation.state": poses[i],
            "observation.environment_state": target,
            "action": rng.normal(0.0, 0.1, 6).astype(np.float32),
        }
        if kind == "demonstrations":
            frame |= {
                "feasibility": f[i : i + 1],
                "feasibility.pose": pose_f[i],
                "weight": weight[i : i + 1],
                "haptic.pwm": pwm[i : i + 1],
            }
        frames.append(frame)
    return frames


def make_fabco_dataset(
    root: Path,
    repo_id: str = "fabco/test-demos",
    *,
    kind: Literal["demonstrations", "robot"] = "demonstrations",
    lengths: tuple[int, ...] = (12, 9),
    fps: int = FPS,
    seed: int = 0,
    sidecar: bool = True,
    zero_weight_episodes: tuple[int, ...] = (),
) -> Path:
    """Record a finalized FABCO dataset at ``root`` (must not exist); returns ``root``.

    ``lengths`` gives the number of frames of each episode; ``sidecar=False`` leaves out
    ``meta/fabco.json``; the episodes in ``zero_weight_episodes`` are infeasible on every frame,
    so their weight is 0 (demonstrations FPL rejects).
    """
    features = DEMO_FEATURES if kind == "demonstrations" else ROBOT_FEATURES
    ds = LeRobotDataset.create(
        repo_id, fps=fps, features=features, root=root, robot_type="fabco_sim", use_videos=False
    )
    rng = np.random.default_rng(seed)
    for episode, length in enumerate(lengths):
        for frame in _frames(kind, length, rng, infeasible=episode in zero_weight_episodes):
            ds.add_frame({**frame, "task": TASK})
        ds.save_episode()
    ds.finalize()
    if sidecar:
        write_sidecar(root, make_sidecar(kind, len(lengths), fps))
    return root


def write_fabco_dataset(
    root: Path, repo_id: str = "fabco/test-written", lengths: tuple[int, ...] = (4, 3)
) -> Path:
    """Demonstrations written by the toolkit's own writer, one commit per episode, so each
    episode has its own data file (``data/chunk-000/file-00N.parquet``); returns ``root``."""
    from fabco_datasets.writer import FabcoDatasetWriter

    rng = np.random.default_rng(0)
    with FabcoDatasetWriter.open(
        root, repo_id, "demonstrations", task=TASK, robot_limits={}
    ) as writer:
        for episode, length in enumerate(lengths):
            frames = _frames("demonstrations", length, rng)
            arrays = {key: np.stack([f[key] for f in frames]) for key in frames[0]}
            writer.write_episode(arrays, TASK, demo_episode_entry(episode))
    return root


def make_plain_dataset(root: Path, repo_id: str = "someone/plain", length: int = 8) -> Path:
    """A plain LeRobot dataset (``observation.state`` and ``action`` only, no sidecar)."""
    features = {key: ROBOT_FEATURES[key] for key in ("observation.state", "action")}
    ds = LeRobotDataset.create(repo_id, fps=FPS, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(1)
    for _ in range(length):
        ds.add_frame(
            {
                "observation.state": rng.normal(size=6).astype(np.float32),
                "action": rng.normal(size=6).astype(np.float32),
                "task": "anything",
            }
        )
    ds.save_episode()
    ds.finalize()
    return root
