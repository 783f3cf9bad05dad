"""The study's results (``results.json``), figures (PNG) and report (``report.md``).

Everything is read back from the finished cells' JSON (and the rollouts' ``paths.npz``), so a
report can be rebuilt at any time. The statistics are at the level of the subject
(:mod:`fabco_study.statistics`): one outcome per policy (its success fraction and mean
Hausdorff distance over its rollouts), permutation tests across subjects and effect sizes
with 95 % bootstrap intervals; nothing treats the rollouts of one policy as independent.
Every claim of the paper gets a verdict (:mod:`fabco_study.verdicts`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import task_spec
from fabco_study.config import FEEDBACK_CONDITIONS, TASKS, StudyConfig, paper_task
from fabco_study.figures import (
    _dtw_figure,
    _paths_figure,
    _per_demo_figure,
)
from fabco_study.results import (
    ALPHA,
    LABELS,
    PAPER_NOT_SIGNIFICANT,
    PAPER_SUCCESS,
    collect_results,
    headline_decidable,
)

REPORT_DIR = "report"


# ---------------------------------------------------------------------- the report
def _pc(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f}"


def _mean_sd(summary: dict[str, Any], scale: float = 1.0, digits: int = 1) -> str:
    if not summary["n"]:
        return "–"
    sd = "" if summary["sd"] is None else f" ± {summary['sd'] * scale:.{digits}f}"
    return f"{summary['mean'] * scale:.{digits}f}{sd} (n={summary['n']})"


def _p(p: float | None) -> str:
    return "–" if p is None else f"{p:.3g}"


def _order(rates: dict[str, float]) -> str:
    """Methods from the highest rate down, ``=`` between equal rates."""
    ranked = sorted(rates, key=lambda m: -rates[m])
    text = LABELS[ranked[0]]
    for prev, m in zip(ranked, ranked[1:], strict=False):
        text += f" {'=' if rates[m] == rates[prev] else '>'} {LABELS[m]}"
    return text


def _ci(summary: dict[str, Any] | None, scale: float = 100.0, digits: int = 0) -> str:
    if not summary or summary.get("mean") is None:
        return "–"
    text = f"{scale * summary['mean']:.{digits}f}"
    if summary.get("ci95"):
        lo, hi = summary["ci95"]
        text += f" [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]"
    return text


def _diff(test: dict[str, Any] | None, scale: float = 100.0, digits: int = 0) -> str:
    if not test or test.get("difference") is None:
        return "–"
    lo, hi = test["ci95"]
    return (
        f"{scale * test['difference']:+.{digits}f} [{scale * lo:+.{digits}f}, "
        f"{scale * hi:+.{digits}f}], p {_p(test['p'])}"
    )


def _task_section(task: str, r: dict[str, Any], figures: dict[str, str]) -> list[str]:
    success = r["success"]
    lines = [f"## {TASKS[task]}", "", "### Success of the learned policies", ""]
    lines += [
        "One outcome per subject's policy (its success fraction over its rollouts); the mean "
        "over subjects with its 95 % bootstrap interval. Rollout counts for reference.",
        "",
        "| method | subjects | success % [95 % CI] | rollouts | paper % |",
        "|---|---|---|---|---|",
    ]
    for m, s in success.items():
        lines.append(
            f"| {LABELS[m]} | {s['success']['n']} | {_ci(s['success'])} "
            f"| {s['successes']}/{s['trials']} | {s['paper_pc_success']:.1f} |"
        )
    lines += [
        "",
        "Pairwise, row minus column: difference of mean success (percentage points) with its "
        "95 % interval and the two-sided permutation p across subjects; in brackets the "
        "paper's verdict (`+*`/`-*`: significantly higher/lower, `n.s.`).",
        "",
        "| | " + " | ".join(LABELS[m] for m in success) + " |",
        "|---" * (len(success) + 1) + "|",
    ]
    for a in success:
        row = []
        for b in success:
            if a == b:
                row.append("")
                continue
            paper_sig = frozenset({a, b}) not in PAPER_NOT_SIGNIFICANT[paper_task(task)]
            paper_success = PAPER_SUCCESS[paper_task(task)]
            paper_sign = "+" if paper_success[a] > paper_success[b] else "-"
            paper = paper_sign + "*" if paper_sig else "n.s."
            row.append(f"{_diff(r['pairwise']['success'][a][b])} ({paper})")
        lines.append(f"| {LABELS[a]} | " + " | ".join(row) + " |")
    if r["paired_vs_bco"]:
        lines += ["", "The same subjects' FABCO policy against their own BCO policy (paired):", ""]
        for m, t in r["paired_vs_bco"].items():
            lines.append(f"- {LABELS[m]} − BCO: {_diff(t)} (n {t['n']})")
    ours = {m: s["success"]["mean"] for m, s in success.items()}
    paper = {m: PAPER_SUCCESS[paper_task(task)][m] for m in success}
    wp = r["within_policy"]
    spread = wp["max_hausdorff_spread"]
    mixed = None if wp["mixed_outcome_share"] is None else 100 * wp["mixed_outcome_share"]
    lines += [
        "",
        f"- Order in the simulation: {_order(ours)}.",
        f"- Order in the paper: {_order(paper)}.",
        f"- Within one policy: {_pc(mixed)} % of the {wp['policies']} policies had both "
        "successes and failures among their rollouts; the largest Hausdorff spread within a "
        f"policy was {'–' if spread is None else f'{1000 * spread:.1f} mm'} (rollouts start "
        f"from the task's start pose with uniform noise of ±{1000 * wp['start_noise']:g} mm "
        "/ mrad on each component).",
        "",
        "Failure reasons of the rollouts:",
        "",
    ]
    for m, s in success.items():
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items())) or "none"
        lines.append(f"- {LABELS[m]}: {reasons}")
    lines += ["", "### Feasibility-aware policy learning (FPL): first half vs full data", ""]
    if not r["fpl"]:
        lines.append("No visuo-haptic or feedback subjects in this study: no ablation.")
    for group, rows in r["fpl"].items():
        lines += [
            f"Subjects: {group}{' (as in the paper)' if group == 'visuo-haptic' else ''}. "
            "Paired: each subject's FPL policy against the same subject's policy without FPL.",
            "",
            "| data | FABCO % [CI] | w/o FPL % [CI] | paired Δ pp [CI], p | paper % "
            "| Hausdorff FABCO (mm) | w/o FPL (mm) | paired Δ mm [CI], p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for data, row in rows.items():
            a, b = row["fabco"], row["fabco-no-fpl"]
            pa, pb = row["paper_pc_success"]
            lines.append(
                f"| {data} | {_ci(a['success'])} | {_ci(b['success'])} "
                f"| {_diff(row['success_paired'])} | {pa:.1f} / {pb:.1f} "
                f"| {_ci(a['hausdorff'], 1000, 1)} | {_ci(b['hausdorff'], 1000, 1)} "
                f"| {_diff(row['hausdorff_paired'], 1000, 1)} |"
            )
        lines.append("")
    lines += [
        "### Hausdorff distance of the robot paths to the demonstrations (mm)",
        "",
        "| method | mean over subjects [95 % CI] |",
        "|---|---|",
    ]
    for m, s in success.items():
        lines.append(f"| {LABELS[m]} | {_ci(s['hausdorff'], 1000, 1)} |")
    lines += ["", "### Demonstrations", ""]
    lines += [
        "| condition | mean f_t, first demo | mean f_t, last demo [CI] | demos successful (%) "
        "| DTW to mean motion (m) [CI] |",
        "|---|---|---|---|---|",
    ]
    for c, series in r["feasibility_per_demo"].items():
        lines.append(
            f"| {c} | {series['mean'][0]:.3f} | {_ci(r['last_demo_feasibility'][c], 1, 3)} "
            f"| {_mean_sd(r['demo_success'][c], 100)} | {_ci(r['dtw'][c], 1, 3)} |"
        )
    tests = "; ".join(f"{k}: {_diff(t, 1, 3)}" for k, t in r["dtw_between"].items())
    lines += [
        "",
        f"DTW between feedback arms (subject means, difference m [CI], permutation p): "
        f"{tests or '–'}.",
        "",
        "Per subject (success fractions of the subject's policies, last-demonstration f_t, "
        "mean DTW in m):",
        "",
        "| subject | condition | BCO | FABCO | f_t none | f_t feedback | DTW none | DTW feedback |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for subject, row in r["per_subject"].items():
        cells = [
            "–" if row[k] is None else f"{row[k]:.2f}" if "success" in k else f"{row[k]:.3f}"
            for k in (
                "bco_success",
                "fabco_success",
                "last_f_none",
                "last_f_feedback",
                "dtw_none",
                "dtw_feedback",
            )
        ]
        lines.append(f"| {subject} | {row['condition']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"![feasibility per demonstration]({figures['feasibility']})",
        "",
        f"![speed per demonstration]({figures['speed']})",
        "",
        f"![DTW variability]({figures['dtw']})",
        "",
        f"![robot paths]({figures['paths']})",
        "",
    ]
    return lines


def _within_section(task: str, w: dict[str, Any], subjects: int) -> list[str]:
    lines = [
        f"### {TASKS[task]}: within-subject design",
        "",
        f"Every one of the {subjects} subjects did all three feedback conditions after No FB, "
        "in a counterbalanced order (a cyclic Latin square: each condition once at each "
        "position over every 3 subjects), as one simulated subject that keeps what it learnt. "
        "The between-subject tables above use each subject's first condition only. One "
        "outcome per subject and policy; the mean over subjects with its 95 % bootstrap "
        "interval.",
        "",
        "| method | subjects | success % [95 % CI] | Hausdorff mm [95 % CI] |",
        "|---|---|---|---|",
    ]
    for m, g in w["success"].items():
        lines.append(
            f"| {LABELS[m]} | {g['success']['n']} | {_ci(g['success'])} "
            f"| {_ci(g['hausdorff'], 1000.0, 1)} |"
        )
    lines += [
        "",
        "Paired on the same subjects (first minus second): mean difference with its 95 % "
        "bootstrap interval and the two-sided sign-flip p (with "
        f"{subjects} subjects no p below {w['smallest_paired_p']:.2g} is possible).",
        "",
        "| contrast | success, points | Hausdorff, mm |",
        "|---|---|---|",
    ]
    for name, test in w["paired"].items():
        a, b = name.split(" vs ")
        lines.append(
            f"| {LABELS[a]} vs {LABELS[b]} | {_diff(test['success'])} "
            f"| {_diff(test['hausdorff'], 1000.0, 1)} |"
        )
    positions = ", ".join(f"{int(j) + 1}: {_ci(v)} %" for j, v in w["success_by_position"].items())
    dtw = ", ".join(f"{c} {_ci(v, 1.0, 2)} m" for c, v in w["dtw"].items())
    dtw_tests = "; ".join(f"{k}: {_diff(v, 1.0, 2)}" for k, v in w["dtw_paired"].items())
    lines += [
        "",
        f"FABCO success by position in the order (all conditions): {positions}.",
        "",
        f"DTW variability of the demonstrations per condition: {dtw}; paired: {dtw_tests}.",
        "",
    ]
    return lines


def verdict_table(rows: list[dict[str, str]]) -> list[str]:
    """The Markdown table of every claim's verdict."""
    lines = [
        "| RQ | task | claim | paper | simulation | verdict |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {v['rq']} | {v['task']} | {v['claim']} | {v['paper']} | {v['simulation']} "
        f"| **{v['verdict']}** |"
        for v in rows
    ]
    return lines


ESTIMATOR_NAMES = {
    "fabco": "the box-prior estimator",
    "kinematic": "the arm's kinematic estimator",
    "paper": "the paper's estimator",
}


def _default_estimators(tasks: Sequence[str]) -> str:
    """Which estimator each task's dynamics models use by default, in words."""
    by_estimator: dict[str, list[str]] = {}
    for task in tasks:
        by_estimator.setdefault(task_spec(task).estimator, []).append(task)
    return "; ".join(
        f"{ESTIMATOR_NAMES.get(name, name)} ({', '.join(names)})"
        for name, names in by_estimator.items()
    )


def write_report(config: StudyConfig, root: str | Path) -> Path:
    """Write ``results.json``, the figures and ``report.md`` under ``root/report``; return the
    path of ``report.md``."""
    root = Path(root)
    out = root / REPORT_DIR
    out.mkdir(parents=True, exist_ok=True)
    results = collect_results(config, root)
    limit = RobotLimits().max_linear_speed
    lines = ["# FABCO study in simulation", ""]
    decidable, floor = headline_decidable(config)
    if not decidable:
        lines += [
            f"**This sample cannot decide the paper's claims**: with its subjects per arm the "
            f"smallest subject-level p it can reach is {floor:.2g} (≥ {ALPHA}). The committed "
            "full studies are in `results/study/README.md`.",
            "",
        ]
    lines += [
        f"{config.subjects} simulated subjects (subject k: condition "
        f"{', '.join(f'{i}: {c}' for i, c in enumerate(FEEDBACK_CONDITIONS))} for k mod 3), "
        "each doing a No FB session, then the assigned feedback session; demonstrations per "
        f"session {config.demonstrations}, rollouts per policy {config.rollouts}, dynamics "
        f"{config.dynamics_episodes} robot episodes / {config.dynamics_epochs} epochs, policy "
        f"epochs {config.policy_epochs or 'default'}, seed {config.seed} (which is also the "
        "population the subjects are drawn from).",
        "",
        "Configuration: "
        + (
            "**paper-faithful** (no corrective augmentation in policy training; the paper's "
            "estimator, mean over components with one sigma_f, for feedback and labels)."
            if config.paper_faithful
            else "the toolkit's defaults (policies trained with the corrective augmentation; "
            f"for feedback and labels, {_default_estimators(config.tasks)}); "
            "`--paper-faithful` runs the paper's choices instead."
        ),
        "",
        "Simulated subjects: "
        + (
            "the **feedback** model: they act only on what the feedback shows (where the "
            "figure is red, which component is weak; a vibration without direction, which "
            "they search by trial and error), with noisy, sometimes wrong corrections, speed "
            "that varies within a demonstration and motor noise that grows with speed."
            if config.subject_model == "feedback"
            else "the **oracle** model (its visual review reads the robot's speed limit and "
            "workspace; any vibration triggers every right correction at once)."
        )
        + " `--subject-model` picks the other (docs/study.md).",
        "",
        "Design: "
        + (
            "**within-subject** (every subject does all three feedback conditions in a "
            "counterbalanced order; the between-subject tables use each subject's first "
            "condition, the within-subject tables follow each task's)."
            if config.design == "within"
            else "between-subject, the paper's (each subject one assigned feedback condition); "
            "`--design within` adds the within-subject design."
        ),
        "",
    ]
    sizes = ("demonstrations", "rollouts", "dynamics_episodes", "dynamics_epochs", "policy_epochs")
    paper_sizes = {k: v for k, v in StudyConfig().budget().items() if k in sizes}
    if {k: v for k, v in config.budget().items() if k in sizes} != paper_sizes or (
        config.subjects != 15
    ):
        lines += [
            "**This is not the paper's protocol (15 subjects, 30/8 demonstrations, 10/5 "
            "rollouts, full training budgets): sample sizes are small and the numbers below "
            "test the pipeline, not the method.**",
            "",
        ]
    lines += [
        "The subjects are simulated demonstrators (`fabco_demonstrators.simulated`), not "
        "people: what follows is "
        "what this simulation shows, compared with the paper's numbers; where they differ, "
        "the simulation does not reproduce the paper.",
        "",
    ]
    for task, r in results["tasks"].items():
        figures = {
            "feasibility": _per_demo_figure(
                r["feasibility_per_demo"],
                "mean feasibility f_t",
                f"{TASKS[task]}: feasibility per demonstration",
                out / f"feasibility_{task}.png",
                None,
            ).name,
            "speed": _per_demo_figure(
                r["speed_per_demo"],
                "mean tip speed (m/s)",
                f"{TASKS[task]}: speed per demonstration",
                out / f"speed_{task}.png",
                limit,
            ).name,
            "dtw": _dtw_figure(config, root, task, out / f"dtw_{task}.png").name,
            "paths": _paths_figure(config, root, task, out / f"paths_{task}.png").name,
        }
        r["figures"] = figures
        lines += _task_section(task, r, figures)
        if "within" in r:
            lines += _within_section(task, r["within"], config.subjects)
    lines += ["## Verdicts on the paper's claims", "", *verdict_table(results["verdicts"]), ""]
    lines += [
        "## Methods of the tables",
        "",
        "- Unit of replication: the subject. Each policy's rollouts on the simulated robot "
        "(`evaluate_policy`) give one outcome: its success fraction and mean Hausdorff "
        "distance. A FABCO policy that FPL could not train (every selected step below the "
        "thresholds) counts its rollouts as failures (`no_policy`).",
        "- Tests (`fabco_study.statistics`): two-sided permutation tests of the difference in "
        "mean subject outcomes (exact up to 200k splits), sign-flip permutation tests for "
        "paired outcomes of the same subjects; 95 % percentile bootstrap intervals resampling "
        "subjects. The paper reports pairwise t-/Wald tests on pooled trials.",
        "- Hausdorff: exact symmetric Hausdorff distance between a rollout's tip path and all "
        "demonstrations of the session its policy learnt from.",
        "- DTW: exact DTW (`fabco_envs.metrics.dtw_distance`) between each demonstration and "
        "the session's mean motion, both resampled uniformly in time to 200 points; one mean "
        "per subject and session.",
        "- Verdicts (`fabco_study.verdicts`): reproduced = the paper's direction and, where "
        "the paper reports significance, p < 0.05 at subject level; partly = the direction "
        "only; not reproduced = the opposite direction. The paper's one claim of no "
        "difference (FPL with the full data) is reproduced whenever p >= 0.05, which a small "
        "sample gives whatever the difference: read it with the paired difference beside it.",
        "",
    ]
    (out / "results.json").write_text(json.dumps(results, indent=2))
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
