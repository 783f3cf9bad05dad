"""How well the dynamics models tell feasible from infeasible motion, on held-out robot data.

Three kinds of test motion are built from robot episodes never used in training:

- **feasible**: the poses the robot itself executed, where they stay inside the task
  workspace (the volume the robot is permitted, :mod:`fabco_envs.workspace`);
- **over-speed**: each executed path (its geometry, with its orientations) re-timed to move
  at twice the robot's linear speed limit: every step is infeasible;
- **excursion**: each executed path with a detour, at a feasible pace, out to 50 mm beyond
  a face of the task workspace (not the table), a short hold, and back; the steps whose
  pose lies past the workspace are infeasible.

For each: the median f_t, the share of steps with weight 1
(f_t >= kappa) and with vibration (s_PWM > 0, i.e. 1 - f_t >= tau), and the AUROC of f_t
between feasible and infeasible steps, plus the IDM/FDM errors in mm and mrad.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fabco_dynamics.held_out import (
    auroc,
    excursion_path,
    overspeed_replay,
    step_summary,
)
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.training import transitions
from fabco_envs.robot_episodes import RobotEpisode
from fabco_envs.workspace import workspace_excess
from fabco_feasibility.scores import (
    DEFAULT_KAPPA,
    DEFAULT_TAU,
    pose_difference,
)


def evaluate_feasibility(
    models: DynamicsModels,
    episodes: Sequence[RobotEpisode],
    seed: int = 0,
    kappa: float = DEFAULT_KAPPA,
    tau: float = DEFAULT_TAU,
) -> dict[str, Any]:
    """Feasibility figures of ``models`` on held-out robot ``episodes`` (see module docstring)."""
    rng = np.random.default_rng(seed)
    low, high = models.spec.workspace
    replays, detours, past = [], [], []
    for episode in episodes:
        replay = overspeed_replay(
            episode.poses, 2 * models.robot_limits.max_linear_speed, models.dt
        )
        if len(replay) >= 2:
            replays.append(replay)
        detour = excursion_path(episode.poses, low, high, rng, models.dt)
        detours.append(detour)
        past.append(np.any(workspace_excess(detour[:, :3], low, high) > 0, axis=1))
    # All sequences labelled together (one batch for the arm's IK and the networks).
    scored = models.feasibility_many([e.poses for e in episodes] + replays + detours)
    # A robot episode's steps past the workspace are the robot's, but the task forbids them.
    inside = [~np.any(workspace_excess(e.poses[:, :3], low, high) > 0, axis=1) for e in episodes]
    feasible_f = np.concatenate(
        [r.f_t[k] for r, k in zip(scored[: len(episodes)], inside, strict=True)]
    )
    overspeed_f = np.concatenate([r.f_t for r in scored[len(episodes) : -len(detours)]])
    excursion_f = np.concatenate(
        [r.f_t[mask] for r, mask in zip(scored[-len(detours) :], past, strict=True)]
    )
    return {
        "feasible": step_summary(feasible_f, kappa, tau),
        "overspeed_2x": step_summary(overspeed_f, kappa, tau),
        "excursion_50mm": step_summary(excursion_f, kappa, tau),
        "auroc": auroc(feasible_f, np.concatenate([overspeed_f, excursion_f])),
        "auroc_overspeed": auroc(feasible_f, overspeed_f),
        "auroc_excursion": auroc(feasible_f, excursion_f),
    }


def model_errors(models: DynamicsModels, episodes: Sequence[RobotEpisode]) -> dict[str, Any]:
    """Held-out IDM action MAE and FDM next-pose MAE per component (mm, mrad; mm/s, mrad/s);
    the actions are the kind the models were trained on (``models.idm_target``)."""
    data = transitions(episodes, models.idm_past, models.idm_target, models.robot_limits, models.dt)
    actions = models.inverse_window(data["window"])
    delta = models.forward_delta(data["prev"], data["pose"], data["action"])
    fdm_error = np.abs(pose_difference(data["next"] - data["pose"], delta))
    names = ["x", "y", "z", "roll", "pitch", "yaw"]
    action_names = ["vx", "vy", "vz", "wx", "wy", "wz"]
    return {
        "idm_action_mae": {
            n: float(v) * 1000
            for n, v in zip(action_names, np.abs(actions - data["action"]).mean(0), strict=True)
        },
        "idm_action_mae_units": "mm/s, mrad/s",
        "fdm_next_pose_mae": {
            n: float(v) * 1000 for n, v in zip(names, fdm_error.mean(0), strict=True)
        },
        "fdm_next_pose_mae_units": "mm, mrad",
        "transitions": int(len(actions)),
    }


def dynamics_report(
    models: DynamicsModels,
    paper_sigma: float,
    test_episodes: Sequence[RobotEpisode],
    seed: int = 0,
) -> dict[str, Any]:
    """The ``report.json`` content: held-out model errors and the feasibility figures of the
    default estimator and of the paper's formula (mean over components, one sigma_f); for the
    v1 arm (kinematic estimator) also ``arm_sets``: the figures of ``paper``, ``fabco`` and
    ``kinematic`` on the arm's held-out sets (:mod:`fabco_dynamics.arm_sets`)."""
    paper = models.with_estimator("paper", paper_sigma)
    report = {
        "task": models.task,
        "fps": models.fps,
        "test_episodes": len(test_episodes),
        "errors": model_errors(models, test_episodes),
        "estimator": {
            "name": models.estimator,
            "aggregation": models.aggregation,
            "sigma_f": models.sigma_f.tolist(),
            "sigma_reach": models.sigma_reach,
            "kappa": DEFAULT_KAPPA,
            "tau": DEFAULT_TAU,
            "figures": evaluate_feasibility(models, test_episodes, seed),
        },
        "paper_estimator": {
            "name": "paper",
            "aggregation": "mean",
            "sigma_f": paper_sigma,
            "kappa": DEFAULT_KAPPA,
            "tau": DEFAULT_TAU,
            "figures": evaluate_feasibility(paper, test_episodes, seed),
        },
    }
    if models.kinematics is not None:
        # The arm's held-out sets (fabco_dynamics.arm_sets), for the three estimators.
        from fabco_dynamics.arm_sets import arm_evaluation_sets, evaluate_arm_feasibility

        sets = arm_evaluation_sets(models.spec, test_episodes, seed)
        variants = {
            "paper": paper,
            "fabco": models.with_estimator("fabco", models.sigma_f),
            models.estimator: models,
        }
        report["arm_sets"] = {n: evaluate_arm_feasibility(m, sets) for n, m in variants.items()}
    return report
