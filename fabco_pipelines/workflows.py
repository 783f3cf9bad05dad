"""End-to-end steps that join datasets, envs and models (what the CLIs and the study run).

- :func:`train_dynamics_models`: robot data (recorded, or read from a LeRobot dataset) ->
  trained and calibrated dynamics models + ``report.json``.
- :func:`train_policy_from_dataset`: a labelled demonstration dataset -> a trained
  :class:`ChunkingPolicy` + loss curve + ``training.json``.
- :func:`evaluate_policy_dir`: a saved policy (folder or Hub repo) -> robot rollouts +
  ``eval_info.json`` + path figures, with a demonstration dataset as the reference.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from fabco_datasets.episodes import read_sidecar
from fabco_datasets.robot_recording import record_robot_data
from fabco_datasets.validation import load_valid_episodes
from fabco_dynamics.evaluation import dynamics_report
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import (
    DynamicsTrainingConfig,
    RobotEpisode,
    paper_sigma_f,
    torch_threads,
    train_dynamics,
)
from fabco_envs.robot import RobotLimits
from fabco_envs.robot_episodes import RobotDataConfig
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_hub.models import load_model
from fabco_pipelines.cli_support import check_output_dir, follow_link
from fabco_pipelines.plain_robot_data import (
    DEFAULT_POSE_KEY,
    DEFAULT_TWIST_KEY,
    plain_robot_episodes,
)
from fabco_policies.evaluation import EvaluationConfig, evaluate_policy
from fabco_policies.lerobot_plugin.conversion import (
    lerobot_policy_type,
    load_lerobot_chunking_policy,
)
from fabco_policies.policy import ChunkingPolicy
from fabco_policies.training import (
    NoFeasibleStepsError,
    PolicyTrainingConfig,
    plot_loss_curve,
    train_policy,
)

PAPER_IDM = {"idm_input": "paper", "idm_target": "commanded", "pose_noise": 0.0}
"""``train_dynamics`` arguments of the paper's IDM."""
ROBOT_DATA_DIR = "robot_data"
"""Where :func:`train_dynamics_models` records robot data inside its output folder."""
REPORT_FILE = "report.json"
TRAINING_FILE = "training.json"
LOSS_FIGURE = "loss.png"
POLICY_COLUMNS = ("observation.state", "action", "feasibility", "weight")
"""Columns a demonstration dataset needs for policy learning (the labels come from
``fabco-dataset record``)."""
EpisodeSelection = Literal["all", "first-half"] | list[int]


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
        for e in load_valid_episodes(root, required=("observation.state", "action"))
    ]


def train_dynamics_models(
    env_id: TaskSpec | str,
    output_dir: str | Path,
    *,
    episodes: int = RobotDataConfig.episodes,
    seed: int = DynamicsTrainingConfig.seed,
    dataset_root: str | Path | None = None,
    epochs: int = DynamicsTrainingConfig.epochs,
    robot_limits: RobotLimits | None = None,
    progress: bool = True,
    paper_idm: bool = False,
    pose_key: str | None = None,
    joint_positions: str | None = None,
    twist_key: str | None = None,
) -> DynamicsRun:
    """Record (or read) robot data, train and calibrate the dynamics models, write them and
    ``report.json`` to ``output_dir``. Defaults: :class:`RobotDataConfig`,
    :class:`DynamicsTrainingConfig`.

    Args:
        env_id: the task env (its spec, id or short name).
        output_dir: where the models (``config.json`` + ``model.safetensors``) and the report go.
        episodes: random references to record (ignored with an existing ``dataset_root``).
        seed: seeds the robot data, the split and the training.
        dataset_root: a robot-data LeRobot dataset to read instead of recording; if it does
            not exist yet, the data are recorded there.
        epochs: training epochs.
        robot_limits: the robot (default ``RobotLimits()``).
        progress: tqdm progress bars.
        paper_idm: train the paper's IDM (three raw poses -> commanded twist, no input
            noise) instead of the default (``docs/labels.md``).
        pose_key, joint_positions, twist_key: where a ``dataset_root`` recorded by plain
            LeRobot (no FABCO sidecar) holds the tool pose or the Panda's joint positions,
            and the commanded twist (:func:`~fabco_pipelines.plain_robot_data.plain_robot_episodes`;
            defaults ``observation.state`` and ``action``). Refused for FABCO robot data.
    """
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
        raise ValueError(f"--epochs must be an integer >= 1, got {epochs!r}")
    spec = task_spec(env_id)
    output_dir = check_output_dir(output_dir, "--output-dir")
    limits = robot_limits if robot_limits is not None else RobotLimits()
    root = Path(dataset_root) if dataset_root is not None else output_dir / ROBOT_DATA_DIR
    root = follow_link(root, "--dataset-root")
    if dataset_root is not None and root.exists() and not root.is_dir():
        raise ValueError(f"--dataset-root {root} is a file, not a dataset folder")
    fresh = not root.exists() or not any(root.iterdir())
    if fresh:
        check_output_dir(root, "--dataset-root")
    plain = _is_plain_robot_data(root, fresh, limits, pose_key or joint_positions or twist_key)
    start = time.perf_counter()
    if plain:  # read (and checked) before anything is written
        if pose_key is None and joint_positions is None:
            pose_key = DEFAULT_POSE_KEY
        twist_key = twist_key or DEFAULT_TWIST_KEY
        data = plain_robot_episodes(
            root, spec, pose_key=pose_key, joint_positions=joint_positions, twist_key=twist_key
        )
    output_dir.mkdir(parents=True, exist_ok=True)
    if not plain:
        if dataset_root is None or fresh:
            record_robot_data(
                spec, root, episodes=episodes, seed=seed, robot_limits=limits, progress=progress
            )
        data = robot_episodes(root, spec.env_id)
    collect_s = time.perf_counter() - start
    idm = PAPER_IDM if paper_idm else {}
    # Training and the report's inference on one thread (see torch_threads).
    with torch_threads(DynamicsTrainingConfig.threads):
        result = train_dynamics(
            data,
            spec,
            robot_limits=limits,
            epochs=epochs,
            seed=seed,
            progress=progress,
            **idm,
        )
        calibration = [data[i] for i in result.split.calibration]
        paper_sigma = paper_sigma_f(result.models, calibration, seed=seed)
        test = [data[i] for i in result.split.test]
        report = dynamics_report(result.models, paper_sigma, test, seed)
    if plain:
        named = {"pose_key": pose_key, "joint_positions": joint_positions, "twist_key": twist_key}
        report["robot_data_features"] = {k: v for k, v in named.items() if v is not None}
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


def _is_plain_robot_data(
    root: Path, fresh: bool, limits: RobotLimits, named_feature: str | None
) -> bool:
    """Whether ``root`` holds robot data recorded by plain LeRobot (no FABCO sidecar), after
    checking that FABCO robot data have ``limits`` and that features are named only for a
    plain dataset."""
    plain = False
    if not fresh:
        try:
            recorded = read_sidecar(root).get("robot_limits")
        except FileNotFoundError:
            plain = True
        else:
            if recorded is not None and RobotLimits.from_dict(recorded) != limits:
                raise ValueError(
                    f"{root} was recorded with robot limits {recorded}, not {limits.to_dict()}"
                )
    if named_feature is not None and not plain:
        what = "there is none at" if fresh else "it is FABCO robot data at"
        raise ValueError(
            f"--pose-key, --joint-positions and --twist-key read robot data recorded by plain "
            f"LeRobot; {what} {root}"
        )
    return plain


@dataclass(frozen=True)
class PolicyRun:
    """What :func:`train_policy_from_dataset` produced: the policy, ``training.json``'s
    content and where they were written."""

    policy: ChunkingPolicy
    report: dict[str, Any]
    output_dir: Path


def _demonstration_sidecar(root: Path) -> dict[str, Any]:
    sidecar = read_sidecar(root)
    if sidecar.get("kind") != "demonstrations":
        raise ValueError(
            f"{root} is not a demonstration dataset (sidecar kind {sidecar.get('kind')!r})"
        )
    return sidecar


def select_episodes(sidecar: dict[str, Any], episodes: EpisodeSelection) -> list[int]:
    """Dataset episode indices chosen by ``episodes`` from a demonstration ``sidecar``.

    ``"all"``: every episode; ``"first-half"``: per session (same condition, subject and
    demonstrator), the demonstrations with ``demonstration_index`` < ceil(M / 2) of its M (the
    paper's first-half ablation); a list: those episode indices (each must exist).
    """
    entries = {int(k): e for k, e in sidecar["episodes"].items()}
    if isinstance(episodes, str):
        if episodes == "all":
            return sorted(entries)
        if episodes != "first-half":
            raise ValueError(f"episodes must be 'all', 'first-half' or a list, got {episodes!r}")
        sessions: dict[tuple, list[int]] = {}
        for e in entries.values():
            key = (e.get("condition"), e.get("subject"), e.get("demonstrator"))
            sessions.setdefault(key, []).append(int(e["demonstration_index"]))
        count = {key: len(indices) for key, indices in sessions.items()}
        return sorted(
            ix
            for ix, e in entries.items()
            if int(e["demonstration_index"])
            < -(-count[(e.get("condition"), e.get("subject"), e.get("demonstrator"))] // 2)
        )
    chosen = sorted({int(i) for i in episodes})
    if missing := [i for i in chosen if i not in entries]:
        raise ValueError(f"no episodes {missing} in the dataset (it has 0..{len(entries) - 1})")
    if not chosen:
        raise ValueError("the episode list is empty")
    return chosen


def policy_episodes(
    root: str | Path, episodes: EpisodeSelection = "all"
) -> list[dict[str, np.ndarray]]:
    """Training episodes of the labelled demonstration dataset at ``root``.

    Returns one dict per chosen episode (:func:`select_episodes`): ``states`` (T, 6)
    ``observation.state`` (m, rad), ``actions`` (T, 6) the IDM ``action`` (m/s, rad/s),
    ``weights`` (T,) ``weight``, ``feasibility`` (T,) and ``episode_index``. Raises
    ``ValueError`` naming the missing label columns (and ``fabco-dataset record``, which adds
    them) for an unlabelled dataset, and for a dataset that is not of demonstrations.
    """
    root = Path(root)
    sidecar = _demonstration_sidecar(root)
    chosen = set(select_episodes(sidecar, episodes))
    return [
        {
            "states": e["observation.state"].astype(np.float64),
            "actions": e["action"].astype(np.float64),
            "weights": e["weight"].astype(np.float64),
            "feasibility": e["feasibility"].astype(np.float64),
            "episode_index": e["episode_index"],
        }
        for e in load_valid_episodes(root, required=POLICY_COLUMNS)
        if e["episode_index"] in chosen
    ]


def train_policy_from_dataset(
    dataset_root: str | Path,
    output_dir: str | Path,
    *,
    fpl: bool = PolicyTrainingConfig.fpl,
    episodes: EpisodeSelection = "all",
    seed: int = PolicyTrainingConfig.seed,
    epochs: int | None = PolicyTrainingConfig.epochs,
    corrective_noise: tuple[float, float] | None = PolicyTrainingConfig.corrective_noise,
    history: int = PolicyTrainingConfig.history,
    label_lead: float | None = PolicyTrainingConfig.label_lead,
    labels: str = PolicyTrainingConfig.labels,
    progress: bool = True,
    figures: bool = True,
) -> PolicyRun:
    """Train a policy on a labelled demonstration dataset and save it to ``output_dir``.

    Writes ``config.json`` + ``model.safetensors`` (``save_pretrained``, with the class
    tag), ``loss.png`` (the loss curve, unless ``figures`` is false) and ``training.json``
    (dataset, task, episodes used, ``fpl``, seed, epochs, share of steps with weight 1,
    samples, final loss, time). The
    policy gets the dataset's task, fps and robot limits. Defaults:
    :class:`PolicyTrainingConfig` (``epochs`` None: its default too). Raises
    ``ValueError`` before training when ``validate_dataset`` finds a problem (labels that
    disagree, a sidecar task that does not fit the data, implausible units, …) or the
    dataset lacks labels, and :class:`NoFeasibleStepsError` (a ``ValueError``) when every
    used weight is zero (with ``fpl``).
    """
    dataset_root = Path(dataset_root)
    output_dir = check_output_dir(output_dir, "--output-dir")
    sidecar = _demonstration_sidecar(dataset_root)
    data = policy_episodes(dataset_root, episodes)  # validated; missing labels named first
    if not data:
        raise ValueError(f"{dataset_root}: no episodes selected by {episodes!r}")
    weights = np.concatenate([e["weights"] for e in data])
    if fpl and not weights.sum() > 0:
        raise NoFeasibleStepsError(
            f"{dataset_root}: every training weight of the {len(data)} selected episodes is zero "
            "(feasibility-aware policy learning rejects all of them); record more feasible "
            "demonstrations, or train without FPL (--no-fpl)"
        )
    kwargs: dict[str, Any] = {} if epochs is None else {"epochs": epochs}
    policy, log = train_policy(
        data,
        fpl=fpl,
        seed=seed,
        progress=progress,
        task=sidecar.get("task"),
        fps=float(sidecar.get("fps", 20.0)),
        robot_limits=sidecar.get("robot_limits"),
        corrective_noise=corrective_noise,
        history=history,
        label_lead=label_lead,
        labels=labels,
        **kwargs,
    )
    output_dir.mkdir(parents=True, exist_ok=True)
    policy.save_pretrained(output_dir)
    if figures:
        plot_loss_curve(log, output_dir / LOSS_FIGURE)
    report = {
        "dataset": str(dataset_root),
        "task": policy.task,
        "fpl": fpl,
        "seed": seed,
        "corrective_noise": None if corrective_noise is None else list(corrective_noise),
        "history": history,
        "label_lead": label_lead,
        "labels": labels,
        "episodes": episodes if isinstance(episodes, str) else sorted(episodes),
        "episode_indices": [int(e["episode_index"]) for e in data],
        "steps": int(weights.size),
        "weight_one_share": float(np.mean(weights > 0)),
        "rejected_episodes": int(sum(not e["weights"].any() for e in data)),
        "mean_feasibility": float(np.concatenate([e["feasibility"] for e in data]).mean()),
        "epochs": len(log["loss"]),
        "n_samples": log["n_samples"],
        "final_loss": log["loss"][-1],
        "train_time_s": log["train_time_s"],
    }
    (output_dir / TRAINING_FILE).write_text(json.dumps(report, indent=2))
    return PolicyRun(policy, report, output_dir)


def reference_paths(root: str | Path, env_id: str | None = None) -> list[np.ndarray]:
    """The demonstrated tip positions of the demonstration dataset at ``root``, one (T, 3)
    array (m) per episode, each up to and including the frame at which the demonstration
    completed the task (its sidecar's ``success_frame``; the whole episode when it has none):
    a rollout ends at completion, so what the demonstrator did after it (the push to the
    bottom, the lift after the fifth lap) is no part of the path to compare with. Refuses a
    dataset of another task than ``env_id``."""
    root = Path(root)
    sidecar = _demonstration_sidecar(root)
    if env_id is not None and sidecar.get("task") != env_id:
        raise ValueError(f"{root} holds demonstrations of {sidecar.get('task')!r}, not {env_id!r}")
    paths = []
    for e in load_valid_episodes(root, required=("observation.state",)):
        frame = sidecar["episodes"].get(str(e["episode_index"]), {}).get("success_frame")
        end = None if frame is None else frame + 1
        paths.append(e["observation.state"][:end, :3].astype(np.float64))
    return paths


def evaluate_policy_dir(
    policy: str | Path,
    env_id: str,
    output_dir: str | Path,
    *,
    episodes: int = EvaluationConfig.episodes,
    reference_dataset: str | Path | None = None,
    seed: int = EvaluationConfig.seed,
    progress: bool = True,
    start_noise: float | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Load a policy (folder or Hub repo id, via :func:`load_model`; refused if it is for
    another task), roll it out (:func:`fabco_policies.evaluation.evaluate_policy`) with the
    demonstrations of ``reference_dataset`` as reference paths and the start-pose noise
    ``start_noise`` (m, rad; None: the env's), and write the results to ``output_dir`` (with
    the path figures unless ``figures`` is false).
    Returns the eval info. A folder written by ``lerobot-train
    --policy.type=fabco_chunking`` (``.../pretrained_model``) loads as the same policy."""
    check_output_dir(output_dir, "--output-dir")
    config = Path(policy) / "config.json"
    if config.is_file() and lerobot_policy_type(config) is not None:
        model = load_lerobot_chunking_policy(policy, expected_task=env_id)
    else:
        model = load_model(ChunkingPolicy, str(policy), expected_task=env_id)
    references = None
    if reference_dataset is not None:
        references = reference_paths(reference_dataset, env_id)
    return evaluate_policy(
        model,
        env_id,
        episodes,
        seed=seed,
        reference_paths=references,
        output_dir=output_dir,
        progress=progress,
        start_noise=start_noise,
        figures=figures,
    )
