"""Closing the loop in simulation: model-based rollouts against the env, and demonstrations
from suggested starts against the usual starts.

``agreement``: one trained policy is rolled out from ``--starts`` start poses drawn in the
task's start region, once through the dynamics models
(:func:`fabco_policies.model_rollouts.model_rollouts`) and once on the simulated robot
(:func:`fabco_policies.evaluation.evaluate_policy`); printed: the confusion table of the
model's verdict against the env's outcome and the agreement; written: ``agreement.json`` and
``agreement.png`` (the start positions, coloured by cell).

``curve``: per simulated subject, a base session of ``--base`` demonstrations from the usual
start (condition ``--condition``) trains a policy; then, in rounds, ``--step`` more
demonstrations of the same subject (continuing the same session) are added either from the
start poses ``fabco-dataset suggest-starts`` would propose for the current policy
("suggested") or from the usual start ("usual"), and the policy is retrained (FPL, the
trainer's defaults) after each round. Every policy is rolled out on the robot from the same
``--eval-starts`` start poses drawn in the start region (seed 1000, apart from the
suggestions' seeds); its success rate is the subject's outcome. Printed and written
(``curve.json``, ``curve.png``): success against the number of added demonstrations, per
subject and arm, and the agreement of the model verdicts with the env over every evaluated
policy. Every stage is kept on disk: a rerun of the same command reuses the recorded
demonstrations and trained policies it finds (a policy folder counts once its
``training.json`` is written) and redoes only the rollouts.

    python benchmarks/closing_the_loop.py curve --dynamics outputs/dynamics/peg \\
        --subjects 0 1 2 --base 30 --step 4 --rounds 2 --output-dir outputs/closing_the_loop
    python benchmarks/closing_the_loop.py agreement --policy DIR --dynamics DIR \\
        --demonstrations ROOT --output-dir outputs/agreement
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fabco_datasets.episodes import read_info, read_sidecar
from fabco_dynamics.models import DynamicsModels
from fabco_envs.start_poses import sample_start_poses
from fabco_hub.models import load_model
from fabco_pipelines.recording import record_session
from fabco_pipelines.workflows import reference_paths, train_policy_from_dataset
from fabco_policies.evaluation import evaluate_policy
from fabco_policies.model_rollouts import agreement, confusion_table, model_rollouts
from fabco_policies.policy import ChunkingPolicy
from fabco_policies.start_suggestions import suggest_starts

EVAL_SEED = 1000
CELLS = {
    (True, False): ("model fail / env fail", "tab:red"),
    (True, True): ("model fail / env success", "tab:orange"),
    (False, False): ("model success / env fail", "tab:purple"),
    (False, True): ("model success / env success", "tab:green"),
}


def compare(
    policy: ChunkingPolicy, models: DynamicsModels, starts: np.ndarray, references: list
) -> dict[str, Any]:
    """Model verdicts and env outcomes of ``policy`` from ``starts`` (N, 6)."""
    t0 = time.perf_counter()
    predicted = model_rollouts(policy, models, starts, reference_paths=references)
    model_s = time.perf_counter() - t0
    env = evaluate_policy(
        policy, models.task, len(starts), start_poses=starts, reference_paths=references
    )
    success = np.array([e["success"] for e in env["per_episode"]])
    return {
        "predicted_failure": predicted.predicted_failure.tolist(),
        "reasons": [predicted.reasons(i) for i in range(len(starts))],
        "env_success": success.tolist(),
        "env_failure": [e["failure"] for e in env["per_episode"]],
        "model_s": model_s,
        "env_s": env["aggregated"]["eval_s"],
    }


def plot_agreement(env_id: str, starts: np.ndarray, fail: list, ok: list, path: Path) -> None:
    """Start positions in the x-y and x-z views, coloured by confusion cell."""
    figure = Figure(figsize=(10, 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    for column, (h, v) in enumerate(((0, 1), (0, 2))):
        ax = figure.add_subplot(1, 2, column + 1)
        for key, (label, colour) in CELLS.items():
            mask = (np.asarray(fail) == key[0]) & (np.asarray(ok) == key[1])
            if mask.any():
                ax.scatter(starts[mask, h], starts[mask, v], s=25, color=colour, label=label)
        ax.set_xlabel(f"{'xyz'[h]} (m)")
        ax.set_ylabel(f"{'xyz'[v]} (m)")
        ax.set_aspect("equal", adjustable="datalim")
    figure.axes[0].legend(fontsize="small", loc="best")
    figure.suptitle(f"{env_id}: model-based verdict vs env rollout, per start pose")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)


def _agreement(args: argparse.Namespace) -> None:
    models = load_model(DynamicsModels, args.dynamics)
    policy = load_model(ChunkingPolicy, args.policy, expected_task=models.task)
    references = reference_paths(args.demonstrations, models.task)
    starts = sample_start_poses(models.spec, args.starts, EVAL_SEED)
    result = compare(policy, models, starts, references)
    summary = agreement(result["predicted_failure"], result["env_success"])
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "agreement.json").write_text(json.dumps({**summary, **result}, indent=2))
    plot_agreement(
        models.task,
        starts,
        result["predicted_failure"],
        result["env_success"],
        out / "agreement.png",
    )
    print(confusion_table(summary))
    print(f"model rollouts {result['model_s']:.1f} s, env rollouts {result['env_s']:.1f} s")


def _record(env_id, root, dynamics, condition, subject, episodes, starts=None) -> None:
    record_session(
        env_id,
        condition,
        "sim",
        subject=subject,
        episodes=episodes,
        dynamics=dynamics,
        root=root,
        figures_dir=root.parent / "figures",
        progress=False,
        start_poses=starts,
    )


def _episodes(root: Path) -> int:
    """Episodes saved at ``root`` (0 when there is no dataset yet)."""
    return read_info(root)["total_episodes"] if (root / "meta" / "info.json").is_file() else 0


def _policy(root: Path, out: Path, total: int) -> ChunkingPolicy:
    """The policy trained on the first ``total`` episodes at ``root``: loaded from ``out``
    when it was trained there on as many, else trained (FPL, the trainer's defaults)."""
    report = out / "training.json"
    if report.is_file() and len(json.loads(report.read_text())["episode_indices"]) == total:
        return load_model(ChunkingPolicy, str(out))
    return train_policy_from_dataset(root, out, episodes=list(range(total)), progress=False).policy


def _curve(args: argparse.Namespace) -> None:
    torch.set_num_threads(1)
    dynamics = Path(args.dynamics)
    models = load_model(DynamicsModels, str(dynamics))
    env_id = models.task
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    eval_starts = sample_start_poses(models.spec, args.eval_starts, EVAL_SEED)
    results: dict[str, Any] = {
        "task": env_id,
        "condition": args.condition,
        "base": args.base,
        "step": args.step,
        "rounds": args.rounds,
        "eval_starts": eval_starts.tolist(),
        "subjects": {},
    }
    verdicts: list[bool] = []
    outcomes: list[bool] = []
    for subject in args.subjects:
        t0 = time.perf_counter()
        base = out / f"subject{subject}" / "base"
        if not base.exists():
            _record(env_id, base, dynamics, args.condition, subject, args.base)
        entry: dict[str, Any] = {}
        base_policy = _policy(base, out / f"subject{subject}" / "policy_base", args.base)
        compared = compare(base_policy, models, eval_starts, reference_paths(base, env_id))
        verdicts += compared["predicted_failure"]
        outcomes += compared["env_success"]
        for arm in ("suggested", "usual"):
            root = out / f"subject{subject}" / arm
            if not root.exists():
                shutil.copytree(base, root)
            policy = base_policy
            success = [float(np.mean(compared["env_success"]))]
            for r in range(1, args.rounds + 1):
                total = args.base + r * args.step
                if _episodes(root) < total:
                    starts = None
                    if arm == "suggested":
                        starts = suggest_starts(
                            policy,
                            models,
                            reference_paths(root, env_id)[: total - args.step],
                            count=args.step,
                            seed=r,
                        ).poses[_episodes(root) - (total - args.step) :]  # a resumed round
                    _record(env_id, root, dynamics, args.condition, subject, total, starts)
                policy = _policy(root, out / f"subject{subject}" / f"policy_{arm}_{r}", total)
                result = compare(policy, models, eval_starts, reference_paths(root, env_id)[:total])
                verdicts += result["predicted_failure"]
                outcomes += result["env_success"]
                success.append(float(np.mean(result["env_success"])))
            entries = read_sidecar(root)["episodes"].values()
            suggested = [e["start_pose"] for e in entries if "start_pose" in e]
            entry[arm] = {"success": success, "suggested_starts": suggested}
        entry["seconds"] = time.perf_counter() - t0
        results["subjects"][str(subject)] = entry
        print(
            f"subject {subject}: success vs added demonstrations "
            f"{[r * args.step for r in range(args.rounds + 1)]}: "
            f"suggested {entry['suggested']['success']}, usual {entry['usual']['success']} "
            f"({entry['seconds']:.0f} s)",
            flush=True,
        )
    summary = agreement(verdicts, outcomes)
    results["agreement"] = summary
    (out / "curve.json").write_text(json.dumps(results, indent=2))
    _plot_curve(results, out / "curve.png")
    added = [r * args.step for r in range(args.rounds + 1)]
    for arm in ("suggested", "usual"):
        rows = np.array([s[arm]["success"] for s in results["subjects"].values()])
        print(
            f"{arm:>9}: mean success over {len(rows)} subjects at +{added}: "
            + ", ".join(f"{100 * v:.0f} %" for v in rows.mean(axis=0))
        )
    print("model verdict vs env, every evaluated policy and eval start:")
    print(confusion_table(summary))


def _plot_curve(results: dict[str, Any], path: Path) -> None:
    added = [r * results["step"] for r in range(results["rounds"] + 1)]
    figure = Figure(figsize=(6, 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    for arm, colour in (("suggested", "tab:blue"), ("usual", "tab:gray")):
        rows = np.array([s[arm]["success"] for s in results["subjects"].values()]) * 100
        for row in rows:
            ax.plot(added, row, color=colour, alpha=0.35, linewidth=1)
        ax.plot(
            added,
            rows.mean(axis=0),
            color=colour,
            marker="o",
            linewidth=2.5,
            label=f"{arm} starts (mean of {len(rows)} subjects)",
        )
    ax.set_xlabel("demonstrations added to the base session")
    ax.set_ylabel("success from the wide start set (%)")
    ax.set_ylim(-3, 103)
    ax.set_xticks(added)
    ax.legend(fontsize="small")
    ax.set_title(
        f"{results['task']}: {results['base']} base demonstrations, "
        f"{len(results['eval_starts'])} eval starts"
    )
    figure.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("agreement")
    p.add_argument("--policy", required=True)
    p.add_argument("--dynamics", required=True)
    p.add_argument("--demonstrations", required=True)
    p.add_argument("--starts", type=int, default=40)
    p.add_argument("--output-dir", default="outputs/closing_the_loop/agreement")
    p.set_defaults(run=_agreement)
    p = sub.add_parser("curve")
    p.add_argument("--dynamics", required=True)
    p.add_argument("--subjects", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--condition", default="visuo-haptic")
    p.add_argument("--base", type=int, default=30)
    p.add_argument("--step", type=int, default=4)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--eval-starts", type=int, default=20)
    p.add_argument("--output-dir", default="outputs/closing_the_loop")
    p.set_defaults(run=_curve)
    args = parser.parse_args(argv)
    args.run(args)


if __name__ == "__main__":
    main()
