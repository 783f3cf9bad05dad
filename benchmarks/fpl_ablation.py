"""Does feasibility-aware policy learning (FPL) matter? A reproducible ablation.

For each task, one labelled demonstration dataset mixes feasible scripted demonstrations
(:mod:`fabco_demonstrators.scripted`) with simulated subjects demonstrating without feedback
(condition ``none``: too fast, often outside the workspace). The same trainer learns a
policy with FPL (weights from the feasibility labels) and without it (``fpl=False``, every
weight 1: BCO), for every seed; each policy is rolled out on the simulated robot. Printed:
success rate (%) and mean Hausdorff distance (mm, executed tip path vs the demonstrated
positions) per condition and seed. Also run with ``--sanity``: trained on feasible scripted
demonstrations only (30 peg / 8 circle), the policy must succeed.

    python benchmarks/fpl_ablation.py                      # both tasks, seeds 0 1
    python benchmarks/fpl_ablation.py --sanity --seeds 0
    python benchmarks/fpl_ablation.py --sanity --seeds 0 --history 3 --label-lead 0.06  # option
    python benchmarks/fpl_ablation.py --sanity --seeds 0 --tasks peg_arm circle_arm --rollouts 10

The v1 (arm) tasks are ``peg_arm`` and ``circle_arm`` (the same demonstration counts).
Dynamics models: ``--dynamics-dir`` holds ``peg/`` and ``circle/`` (``peg_arm/``, ...; default
``outputs/dynamics``, as ``python train.py dynamics`` writes them). Everything else goes to
``--output-dir`` (datasets, policies, eval_info.json, figures, ``summary.json``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from fabco_dynamics.models import DynamicsModels
from fabco_envs.tasks import task_spec
from fabco_pipelines.recording import record_session
from fabco_pipelines.workflows import reference_paths, train_policy_from_dataset
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.training import LABEL_SOURCES, PolicyTrainingConfig

TASKS = {"peg": {"feasible": 30, "rollouts": 10}, "circle": {"feasible": 8, "rollouts": 5}}
TASKS |= {"peg_arm": TASKS["peg"], "circle_arm": TASKS["circle"]}
MIX = {
    "peg": {"subjects": (1, 2), "per_subject": 10},
    "circle": {"subjects": (1, 2), "per_subject": 4},
}
MIX |= {"peg_arm": MIX["peg"], "circle_arm": MIX["circle"]}
"""The mixed datasets: the sanity check's feasible scripted demonstrations (``--scripted``,
default the sanity sizes 30 / 8) contaminated with simulated subjects' demonstrations
without feedback (subjects 1 and 2: 10 each for the peg, 4 each for the circle)."""


def _dynamics(source: Path, out: Path) -> Path:
    """The dynamics models re-saved with the class tag (for folders whose config.json has none)."""
    if not (out / "config.json").is_file():
        if not (source / "config.json").is_file():
            raise SystemExit(
                f"{source}: no dynamics models there (train.py dynamics --env ... --output-dir "
                f"{source}, or leave the task out with --tasks)"
            )
        DynamicsModels.from_pretrained(source).save_pretrained(out)
    return out


def _record(env_id: str, root: Path, dynamics: Path, scripted: int, subjects, per_subject):
    if (root / "meta" / "info.json").is_file():
        return
    record_session(
        env_id, "none", "scripted", subject=0, episodes=scripted, dynamics=dynamics, root=root,
        progress=False,
    )  # fmt: skip
    for subject in subjects:
        record_session(
            env_id, "none", "sim", subject=subject, episodes=per_subject, dynamics=dynamics,
            root=root, seed=subject, progress=False,
        )  # fmt: skip


def _run(
    root: Path, out: Path, env_id: str, rollouts: int, fpl: bool, seed: int, history: int,
    label_lead: float | None, labels: str = PolicyTrainingConfig.labels,
) -> dict:  # fmt: skip
    run = train_policy_from_dataset(
        root, out / "policy", fpl=fpl, seed=seed, history=history, label_lead=label_lead,
        labels=labels, progress=False,
    )  # fmt: skip
    info = evaluate_policy(
        run.policy,
        env_id,
        rollouts,
        seed=1000,
        reference_paths=reference_paths(root, env_id),
        output_dir=out / "eval",
    )
    agg = info["aggregated"]
    return {
        "fpl": fpl,
        "seed": seed,
        "pc_success": agg["pc_success"],
        "mean_hausdorff_mm": 1000 * agg["mean_hausdorff"],
        "failures": agg["failures"],
        "weight_one_share": run.report["weight_one_share"],
        "train_time_s": run.report["train_time_s"],
    }


def main(argv: list[str] | None = None) -> None:
    """Run the ablation (or ``--sanity``) and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--dynamics-dir", type=Path, default=Path("outputs/dynamics"))
    parser.add_argument("--output-dir", type=Path, default=Path("outputs/fpl_ablation"))
    parser.add_argument("--sanity", action="store_true", help="feasible demonstrations only")
    parser.add_argument(
        "--scripted",
        nargs=2,
        type=int,
        metavar=("PEG", "CIRCLE"),
        help="feasible scripted demonstrations in the mixed datasets (default: 30 8)",
    )
    parser.add_argument(
        "--rollouts", type=int, help="rollouts per policy (default: 10 peg, 5 circle)"
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (2 contend on a loaded 2-core box)"
    )
    parser.add_argument(
        "--history",
        type=int,
        default=PolicyTrainingConfig.history,
        help="the policy's direction-of-travel window (0: the pose alone)",
    )
    parser.add_argument(
        "--label-lead",
        type=float,
        default=PolicyTrainingConfig.label_lead,
        help="lag (s) inverted on the labels (default 0: as they are; 0.06: the robot's lag)",
    )
    parser.add_argument(
        "--labels",
        choices=LABEL_SOURCES,
        default=PolicyTrainingConfig.labels,
        help="what the policies learn: the IDM's labels or the retimed demonstrations' commands",
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    same_lead = args.label_lead == PolicyTrainingConfig.label_lead
    default = args.history == PolicyTrainingConfig.history and same_lead
    tag = ("" if default else f"_h{args.history}" + (
        "" if same_lead else f"_lead{args.label_lead:g}"
    )) + ("" if args.labels == PolicyTrainingConfig.labels else f"_{args.labels}")  # fmt: skip
    start = time.perf_counter()
    rows = []
    for name in args.tasks:
        task = TASKS[name]
        env_id = task_spec(name).env_id
        dynamics = _dynamics(args.dynamics_dir / name, args.output_dir / f"dynamics_{name}")
        if args.sanity:
            root = args.output_dir / f"{name}_feasible"
            _record(env_id, root, dynamics, task["feasible"], (), 0)
            conditions = (True,)
        else:
            scripted = (
                task["feasible"] if args.scripted is None else args.scripted[name == "circle"]
            )
            root = args.output_dir / f"{name}_mixed_{scripted}"
            mix = MIX[name]
            _record(env_id, root, dynamics, scripted, mix["subjects"], mix["per_subject"])
            conditions = (True, False)
        for seed in args.seeds:
            for fpl in conditions:
                label = "fpl" if fpl else "no_fpl"
                out = args.output_dir / f"{root.name}_{label}_seed{seed}{tag}"
                rollouts = args.rollouts or task["rollouts"]
                result = _run(
                    root, out, env_id, rollouts, fpl, seed, args.history, args.label_lead,
                    args.labels,
                )  # fmt: skip
                row = {
                    "task": name,
                    "history": args.history,
                    "label_lead": args.label_lead,
                    "labels": args.labels,
                    **result,
                }
                rows.append(row)
                print(
                    f"{name:6s} {'FPL   ' if fpl else 'no FPL'} seed {seed}:"
                    f" success {row['pc_success']:5.1f} %"
                    f"  Hausdorff {row['mean_hausdorff_mm']:6.1f} mm"
                    f"  weight-1 share {row['weight_one_share']:.2f}  failures {row['failures']}",
                    flush=True,
                )
    print("\nmeans over seeds:")
    for name in args.tasks:
        for fpl in (True, False):
            mine = [r for r in rows if r["task"] == name and r["fpl"] == fpl]
            if mine:
                print(
                    f"{name:6s} {'FPL   ' if fpl else 'no FPL'}:"
                    f" success {np.mean([r['pc_success'] for r in mine]):5.1f} %"
                    f"  Hausdorff {np.mean([r['mean_hausdorff_mm'] for r in mine]):6.1f} mm"
                    f"  (seeds {[r['seed'] for r in mine]})"
                )
    summary = {"sanity": args.sanity, "rows": rows, "wall_s": time.perf_counter() - start}
    name = ("sanity" if args.sanity else "summary") + tag + ".json"
    (args.output_dir / name).write_text(json.dumps(summary, indent=2))
    print(f"wall time {summary['wall_s']:.0f} s; results in {args.output_dir}")


if __name__ == "__main__":
    main()
