"""The v1 arm's feasibility estimators on feasible demonstrations nobody tuned them on.

The demonstration families of ``fabco_demonstrators.families`` (three peg shapes, three circle
shapes, 0.3 mm motion-capture noise; the arm's estimator is not tuned on them), scored by
dynamics models of the v1 tasks (e.g. ``train.py dynamics --env fabco/PegInsertionArm-v0
--episodes 20``) with the kinematic estimator (the v1 default) and the
box-prior one (``fabco``) sharing the same networks, at the models' calibration for the
families' 0.3 mm capture noise. Per family: median f_t, the shares of
steps at weight 0 (f_t < kappa) and vibrating (1 - f_t >= tau), the lowest f_t; and, as the
ground truth, the steps for which the arm's own controller, tracking the demonstration in
the v1 env, needs a joint faster than its speed limit by more than the 20 % slack (the
singularity set's labelling rule, :func:`fabco_dynamics.arm_sets.controller_joint_rates`).

    uv run python benchmarks/arm_families.py --peg-models outputs/dynamics/peg_arm \\
        --circle-models outputs/dynamics/circle_arm --output results/arm_families.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

import fabco_envs  # noqa: F401  (registers the env ids)
from fabco_demonstrators.families import FAMILIES, JITTER, family
from fabco_dynamics.arm_sets import controller_joint_rates
from fabco_dynamics.held_out import step_summary
from fabco_dynamics.models import DynamicsModels
from fabco_feasibility.arm_scores import ARM_SLACK, velocity_scale
from fabco_feasibility.scores import DEFAULT_KAPPA, DEFAULT_TAU
from fabco_pipelines.provenance import provenance

DEMO_SEED = 100
"""The families' demonstration seed (the held-out seed of ``benchmarks/labels.py``)."""


def shares(f_t: np.ndarray) -> dict[str, float]:
    """:func:`fabco_dynamics.evaluation.step_summary` of the step feasibilities (T,)
    at the default kappa and tau, with the weight-0 share and the lowest f_t."""
    summary = step_summary(f_t, DEFAULT_KAPPA, DEFAULT_TAU)
    return summary | {"weight0": 1.0 - summary["weight_one_share"], "min_f": float(f_t.min())}


def family_figures(models: DynamicsModels, demos: list[np.ndarray]) -> dict:
    """Both estimators' figures on ``demos`` (scored at the families' capture noise,
    :data:`fabco_demonstrators.families.JITTER`) and the controller's over-speed steps."""
    models = models.at_pose_noise(JITTER)
    box = models.with_estimator("fabco", models.sigma_f)
    figures = {
        name: shares(np.concatenate([r.f_t for r in m.feasibility_many(demos)]))
        for name, m in (("kinematic", models), ("fabco", box))
    }
    over = 0
    for poses in demos:
        rates = controller_joint_rates(models.spec, poses, models.dt)
        caps = np.repeat(models.kinematics.max_velocity[None], len(poses), axis=0)
        over += int(np.sum(velocity_scale(rates, caps, ARM_SLACK) < 1.0))
    figures["controller_over_speed"] = over
    figures["steps"] = int(sum(len(p) for p in demos))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peg-models", required=True, help="dynamics models of PegInsertionArm-v0")
    parser.add_argument("--circle-models", required=True, help="... of CircleTracingArm-v0")
    parser.add_argument("--demos", type=int, default=10, help="demonstrations per family")
    parser.add_argument("--output", type=Path, help="write the figures as JSON")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results: dict[str, dict] = {}
    header = (
        f"{'task':8s} {'family':20s} {'steps':>6s} {'kinematic: median/w0/vib/min':>32s} "
        f"{'fabco (box): median/w0/vib/min':>32s} {'controller >1.2x':>17s}"
    )
    print(header)
    for short, folder in (("peg", args.peg_models), ("circle", args.circle_models)):
        models = DynamicsModels.from_pretrained(folder)
        if models.kinematics is None:
            parser.error(f"--{short}-models: {folder} holds models of {models.task}, not of v1")
        v0 = models.task.replace("-v1", "-v0")
        for name in FAMILIES[v0]:
            figures = family_figures(models, family(v0, name, args.demos, seed=DEMO_SEED))
            results[f"{short}/{name}"] = figures
            cells = [
                "{median_f:.3f} / {weight0:.1%} / {vibration_share:.1%} / {min_f:.2f}".format(
                    **figures[e]
                )
                for e in ("kinematic", "fabco")
            ]
            print(
                f"{short:8s} {name:20s} {figures['steps']:6d} {cells[0]:>32s} {cells[1]:>32s} "
                f"{figures['controller_over_speed']:17d}",
                flush=True,
            )
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        payload = {"families": results, "provenance": provenance()}
        args.output.write_text(json.dumps(payload, indent=1) + "\n")


if __name__ == "__main__":
    main()
