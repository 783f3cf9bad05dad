"""End-to-end steps that join datasets, envs and models (what the CLIs and the study run).

- :func:`train_dynamics_models`: robot data (recorded, or read from a LeRobot dataset) ->
  trained and calibrated dynamics models + ``report.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fabco_datasets.episodes import load_episodes, read_sidecar
from fabco_datasets.robot_data import record_robot_data
from fabco_envs.robot import RobotLimits
from fabco_policies.dynamics import DynamicsModels
from fabco_policies.dynamics_evaluation import dynamics_report
from fabco_policies.dynamics_training import RobotEpisode, paper_sigma_f, train_dynamics

ROBOT_DATA_DIR = "robot_data"
"""Where :func:`train_dynamics_models` records robot data inside its output folder."""
REPORT_FILE = "report.json"


@dataclass(frozen=True)
class DynamicsRun:
    """What :func:`train_dynamics_models` produced: the models, the report and where."""

    models: DynamicsModels
    report: dict[str, Any]
    output_dir: Path


def robot_episodes(root: Path, env_id: str | None = None) -> list[RobotEpisode]:
    """Robot episodes of the robot-data dataset at ``root``; refuses another task's data."""
    sidecar = read_sidecar(root)
    if sidecar.get("kind") != "robot":
        raise ValueError(
            f"{root} is not a robot-data dataset (sidecar kind {sidecar.get('kind')!r})"
        )
    if env_id is not None and sidecar.get("task") != env_id:
        raise ValueError(f"{root} holds robot data of {sidecar.get('task')!r}, not {env_id!r}")
    return [
        RobotEpisode(e["observation.state"].astype(float), e["action"].astype(float))
        for e in load_episodes(root, required=("observation.state", "action"))
    ]


def train_dynamics_models(
    env_id: str,
    output_dir: str | Path,
    *,
    episodes: int = 200,
    seed: int = 0,
    dataset_root: str | Path | None = None,
    epochs: int = 100,
    robot_limits: RobotLimits | None = None,
    progress: bool = True,
) -> DynamicsRun:
    """Record (or read) robot data, train and calibrate the dynamics models, write them and
    ``report.json`` to ``output_dir``.

    Args:
        env_id: the task env.
        output_dir: where the models (``config.json`` + ``model.safetensors``) and the report go.
        episodes: random references to record (ignored with an existing ``dataset_root``).
        seed: seeds the robot data, the split and the training.
        dataset_root: a robot-data LeRobot dataset to read instead of recording; if it does
            not exist yet, the data are recorded there.
        epochs: training epochs.
        robot_limits: the robot (default ``RobotLimits()``).
        progress: tqdm progress bars.
    """
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    limits = robot_limits if robot_limits is not None else RobotLimits()
    root = Path(dataset_root) if dataset_root is not None else output_dir / ROBOT_DATA_DIR
    start = time.perf_counter()
    if dataset_root is None or not root.exists():
        record_robot_data(
            env_id, root, episodes=episodes, seed=seed, robot_limits=limits, progress=progress
        )
    else:
        recorded = read_sidecar(root).get("robot_limits")
        if recorded is not None and RobotLimits.from_dict(recorded) != limits:
            raise ValueError(
                f"{root} was recorded with robot limits {recorded}, not {limits.to_dict()}"
            )
    data = robot_episodes(root, env_id)
    collect_s = time.perf_counter() - start
    result = train_dynamics(
        data, env_id, robot_limits=limits, epochs=epochs, seed=seed, progress=progress
    )
    paper_sigma = paper_sigma_f(result.models, [data[i] for i in result.split.calibration])
    report = dynamics_report(result.models, paper_sigma, [data[i] for i in result.split.test], seed)
    report.update(
        {
            "robot_data": str(root),
            "episodes": {
                "train": len(result.split.train),
                "calibration": len(result.split.calibration),
                "test": len(result.split.test),
            },
            "train_transitions": result.history["train_transitions"],
            "epochs": epochs,
            "seed": seed,
            "final_loss": {
                "idm": result.history["idm_loss"][-1],
                "fdm": result.history["fdm_loss"][-1],
            },
            "timing_s": {"robot_data": collect_s, "training": result.history["train_time_s"]},
        }
    )
    result.models.save_pretrained(output_dir)
    (output_dir / REPORT_FILE).write_text(json.dumps(report, indent=2))
    return DynamicsRun(result.models, report, output_dir)
