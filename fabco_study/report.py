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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from fabco_envs.robot import RobotLimits
from fabco_envs.scene import draw_scene
from fabco_envs.tasks import task_spec
from fabco_study.cells import Cell, read_result
from fabco_study.config import FEEDBACK_CONDITIONS, TASKS, StudyConfig, paper_task
from fabco_study.statistics import compare, mean_interval, paired, smallest_p, subject_outcomes
from fabco_study.verdicts import verdicts

ALPHA = 0.05
METHODS = ("fabco-visuo-haptic", "fabco-haptic", "fabco-visual", "bco")
"""The paper's success-rate table columns, in its order."""
LABELS = {
    "fabco-visuo-haptic": "FABCO with visuo-haptic",
    "fabco-haptic": "FABCO with haptic",
    "fabco-visual": "FABCO with visual",
    "bco": "BCO (No FB)",
}
PAPER_SUCCESS = {
    "peg": {"fabco-visuo-haptic": 90.0, "fabco-haptic": 66.0, "fabco-visual": 78.0, "bco": 0.0},
    "circle": {"fabco-visuo-haptic": 88.0, "fabco-haptic": 80.0, "fabco-visual": 60.0, "bco": 26.7},
}
"""Success rates (%) of the paper's tables (peg insertion, circle tracing)."""
PAPER_NOT_SIGNIFICANT = {
    "peg": set(),
    "circle": {frozenset({"fabco-visuo-haptic", "fabco-haptic"})},
}
"""Pairs the paper found not significantly different (every other pair was, p < 0.05)."""
FPL_VARIANTS = {
    "first-half": ("fabco-half", "fabco-half-no-fpl"),
    "full": ("fabco", "fabco-no-fpl"),
}
"""Data condition -> (FABCO, FABCO w/o FPL) policy variants of the ablation."""
PAPER_FPL = {
    "peg": {"first-half": (76.0, 32.0), "full": (90.0, 88.0)},
    "circle": {"first-half": (64.0, 36.0), "full": (88.0, 88.0)},
}
"""The paper's FPL ablation (visuo-haptic data): (FABCO, FABCO w/o FPL) success rates (%)."""
FPL_GROUPS = {"visuo-haptic": ("visuo-haptic",), "all feedback": FEEDBACK_CONDITIONS}
"""Subjects of the ablation: the paper's (visuo-haptic), and every feedback subject pooled."""
CONDITION_ORDER = ("none", *FEEDBACK_CONDITIONS)
COLOURS = {
    "none": "tab:gray",
    "visual": "tab:blue",
    "haptic": "tab:orange",
    "visuo-haptic": "tab:green",
}
REPORT_DIR = "report"


# ---------------------------------------------------------------------- statistics
def _summary(values: Sequence[float]) -> dict[str, Any]:
    arr = np.asarray(values, dtype=float)
    return {
        "n": int(arr.size),
        "mean": float(arr.mean()) if arr.size else None,
        "sd": float(arr.std(ddof=1)) if arr.size > 1 else None,
    }


# ---------------------------------------------------------------------- collecting
def _evaluations(
    config: StudyConfig, root: Path, task: str, variant: str, conditions: Sequence[str]
) -> list[dict[str, Any]]:
    """Rollouts of ``variant`` policies of the subjects assigned one of ``conditions``."""
    rollouts = []
    for subject, condition in config.subject_conditions().items():
        if condition in conditions:
            cell = Cell("evaluations", task, subject, condition, variant)
            rollouts += [e | {"subject": subject} for e in read_result(cell, root)["per_episode"]]
    return rollouts


def _rate(rollouts: list[dict[str, Any]]) -> dict[str, Any]:
    successes = sum(bool(e["success"]) for e in rollouts)
    failures: dict[str, int] = {}
    for e in rollouts:
        if e["failure"] is not None:
            failures[e["failure"]] = failures.get(e["failure"], 0) + 1
    return {
        "successes": successes,
        "trials": len(rollouts),
        "pc_success": 100.0 * successes / len(rollouts) if rollouts else None,
        "failures": failures,
        "hausdorff": _summary([e["hausdorff"] for e in rollouts if e["hausdorff"] is not None]),
    }


def _method_rollouts(config: StudyConfig, root: Path, task: str) -> dict[str, list[dict]]:
    methods = {"bco": _evaluations(config, root, task, "bco", FEEDBACK_CONDITIONS)}
    for condition in FEEDBACK_CONDITIONS:
        methods[f"fabco-{condition}"] = _evaluations(config, root, task, "fabco", (condition,))
    return {m: methods[m] for m in METHODS if methods[m]}


def _sessions(config: StudyConfig, root: Path, task: str) -> dict[str, dict[int, list[dict]]]:
    """Condition -> subject -> the facts of each demonstration of that session."""
    sessions: dict[str, dict[int, list[dict]]] = {c: {} for c in CONDITION_ORDER}
    for subject, condition in config.subject_conditions().items():
        for session in ("none", condition):
            result = read_result(Cell("sessions", task, subject, session), root)
            sessions[session][subject] = result["demonstrations"]
    return {c: s for c, s in sessions.items() if s}


def _per_index(sessions: dict[int, list[dict]], key: str) -> dict[str, list[float | None]]:
    """Mean and sd over subjects of ``key`` at each demonstration index."""
    sessions = list(sessions.values())
    length = max(len(s) for s in sessions)
    columns = [[s[i][key] for s in sessions if i < len(s)] for i in range(length)]
    return {
        "mean": [float(np.mean(c)) for c in columns],
        "sd": [float(np.std(c, ddof=1)) if len(c) > 1 else None for c in columns],
    }


def _values(outcomes: dict[int, dict[str, Any]], key: str) -> list[float]:
    return [o[key] for o in outcomes.values() if o[key] is not None]


def _by_subject(outcomes: dict[int, dict[str, Any]], key: str) -> dict[int, float | None]:
    return {subject: o[key] for subject, o in outcomes.items()}


def _group(outcomes: dict[int, dict[str, Any]], seed: int) -> dict[str, Any]:
    """Subject-level summary of one method: mean success fraction and mean Hausdorff over
    its subjects' policies, each with a 95 % interval."""
    return {
        "success": mean_interval(_values(outcomes, "success"), seed=seed),
        "hausdorff": mean_interval(_values(outcomes, "hausdorff"), seed=seed),
        "per_subject": {str(k): v for k, v in outcomes.items()},
    }


def _within_policy(outcomes: Mapping[str, dict[int, dict[str, Any]]], rollouts) -> dict[str, Any]:
    """How much the rollouts of one policy differ: the share of policies whose rollouts had
    both successes and failures, and the largest Hausdorff spread (m) within a policy."""
    mixed = total = 0
    for runs in rollouts.values():
        by_subject: dict[int, set[bool]] = {}
        for e in runs:
            by_subject.setdefault(int(e["subject"]), set()).add(bool(e["success"]))
        total += len(by_subject)
        mixed += sum(len(v) == 2 for v in by_subject.values())
    spreads = [
        o["hausdorff_spread"]
        for per in outcomes.values()
        for o in per.values()
        if o["hausdorff_spread"] is not None
    ]
    return {
        "policies": total,
        "mixed_outcome_share": mixed / total if total else None,
        "max_hausdorff_spread": max(spreads) if spreads else None,
    }


def collect_results(config: StudyConfig, root: str | Path) -> dict[str, Any]:
    """The study's results (what ``results.json`` holds), from the finished cells."""
    root = Path(root)
    seed = config.seed
    tasks: dict[str, Any] = {}
    for task in config.tasks:
        methods = _method_rollouts(config, root, task)
        outcomes = {m: subject_outcomes(r) for m, r in methods.items()}
        success = {
            m: _rate(r)
            | _group(outcomes[m], seed)
            | {"paper_pc_success": PAPER_SUCCESS[paper_task(task)][m]}
            for m, r in methods.items()
        }
        pairwise = {
            key: {
                a: {
                    b: compare(_values(outcomes[a], key), _values(outcomes[b], key), seed=seed)
                    for b in outcomes
                    if b != a
                }
                for a in outcomes
            }
            for key in ("success", "hausdorff")
        }
        paired_vs_bco = {
            m: paired(
                _by_subject(outcomes[m], "success"),
                _by_subject(outcomes["bco"], "success"),
                seed=seed,
            )
            for m in outcomes
            if m != "bco" and "bco" in outcomes
        }
        fpl: dict[str, Any] = {}
        for group, conditions in FPL_GROUPS.items():
            rows = {}
            for data, (with_fpl, without) in FPL_VARIANTS.items():
                a = _evaluations(config, root, task, with_fpl, conditions)
                b = _evaluations(config, root, task, without, conditions)
                if not a:
                    continue
                oa, ob = subject_outcomes(a), subject_outcomes(b)
                rows[data] = {
                    "fabco": _rate(a) | _group(oa, seed),
                    "fabco-no-fpl": _rate(b) | _group(ob, seed),
                    "success_paired": paired(
                        _by_subject(oa, "success"), _by_subject(ob, "success"), seed=seed
                    ),
                    "hausdorff_paired": paired(
                        _by_subject(oa, "hausdorff"), _by_subject(ob, "hausdorff"), seed=seed
                    ),
                    "paper_pc_success": PAPER_FPL[paper_task(task)][data],
                }
            if rows:
                fpl[group] = rows
        sessions = _sessions(config, root, task)
        dtw = {
            c: {k: float(np.mean([d["dtw"] for d in demos])) for k, demos in ss.items()}
            for c, ss in sessions.items()
        }
        last_f = {
            c: {k: demos[-1]["mean_f"] for k, demos in ss.items()} for c, ss in sessions.items()
        }
        tasks[task] = {
            "env_id": TASKS[task],
            "success": success,
            "pairwise": pairwise,
            "paired_vs_bco": paired_vs_bco,
            "within_policy": _within_policy(outcomes, methods)
            | {"start_noise": config.rollout_start_noise},
            "fpl": fpl,
            "feasibility_per_demo": {c: _per_index(s, "mean_f") for c, s in sessions.items()},
            "speed_per_demo": {c: _per_index(s, "mean_speed") for c, s in sessions.items()},
            "last_demo_feasibility": {
                c: mean_interval(list(v.values()), seed=seed) for c, v in last_f.items()
            },
            "feasibility_gain_vs_none": {
                c: paired(last_f[c], last_f["none"], seed=seed) for c in last_f if c != "none"
            },
            "demo_success": {
                c: _summary([float(d["success"]) for s in ss.values() for d in s])
                for c, ss in sessions.items()
            },
            "dtw": {c: mean_interval(list(v.values()), seed=seed) for c, v in dtw.items()},
            "dtw_vs_none": {c: paired(dtw[c], dtw["none"], seed=seed) for c in dtw if c != "none"},
            "dtw_between": {
                f"{a} vs {b}": compare(list(dtw[a].values()), list(dtw[b].values()), seed=seed)
                for i, a in enumerate(FEEDBACK_CONDITIONS)
                for b in FEEDBACK_CONDITIONS[i + 1 :]
                if a in dtw and b in dtw
            },
            "per_subject": _per_subject_table(config, outcomes, last_f, dtw),
        }
        if config.design == "within":
            tasks[task]["within"] = _within_results(config, root, task)
    results = {"config": config.to_dict(), "tasks": tasks}
    results["verdicts"] = verdicts(results, ALPHA)
    return results


def _within_results(config: StudyConfig, root: Path, task: str) -> dict[str, Any]:
    """The within design: every subject's FABCO policy under each feedback condition and
    its BCO policy, compared on the same subjects (sign-flip tests, paired bootstrap
    intervals); success by position in the order (a learning or fatigue effect); the DTW
    variability of each condition's demonstrations, paired."""
    seed = config.seed
    fabco: dict[str, dict[int, dict[str, Any]]] = {c: {} for c in FEEDBACK_CONDITIONS}
    dtw: dict[str, dict[int, float]] = {c: {} for c in FEEDBACK_CONDITIONS}
    by_period: dict[int, list[float]] = {}
    for subject, order in config.subject_orders().items():
        for period, condition in enumerate(order):
            cell = Cell("evaluations", task, subject, condition, "fabco", period)
            runs = [e | {"subject": subject} for e in read_result(cell, root)["per_episode"]]
            outcome = subject_outcomes(runs)[subject]
            fabco[condition][subject] = outcome
            by_period.setdefault(period, []).append(outcome["success"])
            demos = read_result(Cell("sessions", task, subject, condition), root)["demonstrations"]
            dtw[condition][subject] = float(np.mean([d["dtw"] for d in demos]))
    bco = subject_outcomes(_evaluations(config, root, task, "bco", FEEDBACK_CONDITIONS))
    methods = {f"fabco-{c}": fabco[c] for c in FEEDBACK_CONDITIONS} | {"bco": bco}
    names = list(methods)
    contrasts = {
        f"{a} vs {b}": {
            key: paired(_by_subject(methods[a], key), _by_subject(methods[b], key), seed=seed)
            for key in ("success", "hausdorff")
        }
        for i, a in enumerate(names)
        for b in names[i + 1 :]
    }
    return {
        "orders": {str(k): list(v) for k, v in config.subject_orders().items()},
        "success": {m: _group(o, seed) for m, o in methods.items()},
        "paired": contrasts,
        "success_by_position": {
            str(j): mean_interval(v, seed=seed) for j, v in sorted(by_period.items())
        },
        "dtw": {c: mean_interval(list(v.values()), seed=seed) for c, v in dtw.items()},
        "dtw_paired": {
            f"{a} vs {b}": paired(dtw[a], dtw[b], seed=seed)
            for i, a in enumerate(FEEDBACK_CONDITIONS)
            for b in FEEDBACK_CONDITIONS[i + 1 :]
        },
        "smallest_paired_p": 2.0 / 2.0**config.subjects,
    }


def _per_subject_table(
    config: StudyConfig,
    outcomes: dict[str, dict[int, dict[str, Any]]],
    last_f: dict[str, dict[int, float]],
    dtw: dict[str, dict[int, float]],
) -> dict[str, dict[str, Any]]:
    """Subject -> condition, BCO and FABCO success fraction and Hausdorff, last-demo f_t and
    mean DTW of both sessions."""
    table = {}
    for subject, condition in config.subject_conditions().items():
        fabco = outcomes.get(f"fabco-{condition}", {}).get(subject, {})
        bco = outcomes.get("bco", {}).get(subject, {})
        table[str(subject)] = {
            "condition": condition,
            "bco_success": bco.get("success"),
            "fabco_success": fabco.get("success"),
            "bco_hausdorff": bco.get("hausdorff"),
            "fabco_hausdorff": fabco.get("hausdorff"),
            "last_f_none": last_f.get("none", {}).get(subject),
            "last_f_feedback": last_f.get(condition, {}).get(subject),
            "dtw_none": dtw.get("none", {}).get(subject),
            "dtw_feedback": dtw.get(condition, {}).get(subject),
        }
    return table


def headline_decidable(config: StudyConfig) -> tuple[bool, float]:
    """Whether a study of this size can decide the headline (FABCO visuo-haptic vs BCO at
    subject level, p < 0.05), and the smallest p it can reach."""
    arm = sum(c == "visuo-haptic" for c in config.subject_conditions().values())
    floor = smallest_p(arm, config.subjects)
    return floor < ALPHA, floor


# ---------------------------------------------------------------------- figures
def _new_figure(size: tuple[float, float]) -> Figure:
    figure = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _per_demo_figure(
    per_demo: dict[str, dict[str, list]], ylabel: str, title: str, path: Path, line: float | None
) -> Path:
    figure = _new_figure((7, 4))
    ax = figure.add_subplot()
    for condition, series in per_demo.items():
        x = np.arange(1, len(series["mean"]) + 1)
        mean = np.asarray(series["mean"])
        sd = np.array([np.nan if s is None else s for s in series["sd"]])
        ax.plot(x, mean, marker="o", ms=3, color=COLOURS[condition], label=condition)
        ax.fill_between(x, mean - sd, mean + sd, color=COLOURS[condition], alpha=0.15)
    if line is not None:
        ax.axhline(line, color="tab:red", ls="--", lw=1, label="robot speed limit")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("demonstration")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    figure.savefig(path, dpi=100)
    return path


def _dtw_figure(config: StudyConfig, root: Path, task: str, path: Path) -> Path:
    sessions = _sessions(config, root, task)
    figure = _new_figure((7, 4))
    ax = figure.add_subplot()
    names = list(sessions)
    ax.boxplot(
        [[d["dtw"] for s in sessions[c].values() for d in s] for c in names], tick_labels=names
    )
    ax.set_ylabel("DTW to the session's mean motion (m)")
    ax.set_title(f"{TASKS[task]}: variability of demonstrations")
    ax.grid(True, alpha=0.3)
    figure.savefig(path, dpi=100)
    return path


def _paths_figure(config: StudyConfig, root: Path, task: str, path: Path) -> Path:
    """Executed tip paths of every policy of each method (all subjects), one panel each."""
    panels = [("bco", FEEDBACK_CONDITIONS, "BCO (No FB)")]
    panels += [("fabco", (c,), f"FABCO, {c}") for c in FEEDBACK_CONDITIONS]
    panels += [
        ("fabco-no-fpl", ("visuo-haptic",), "FABCO w/o FPL, full, visuo-haptic"),
        ("fabco-half", ("visuo-haptic",), "FABCO, first half, visuo-haptic"),
        ("fabco-half-no-fpl", ("visuo-haptic",), "FABCO w/o FPL, first half, visuo-haptic"),
    ]
    spec = task_spec(task)
    h, v = spec.figure_views[0]
    figure = _new_figure((16, 7))
    for n, (variant, conditions, title) in enumerate(panels):
        ax = figure.add_subplot(2, 4, n + 1)
        draw_scene(ax, spec, (h, v))
        for subject, condition in config.subject_conditions().items():
            if condition not in conditions:
                continue
            cell = Cell("evaluations", task, subject, condition, variant)
            result = read_result(cell, root)
            if not result["trained"]:
                continue
            with np.load(cell.folder(root) / "paths.npz") as data:
                tips = [data[k] for k in data.files]
            for tip, e in zip(tips, result["per_episode"], strict=True):
                colour = "tab:green" if e["success"] else "tab:red"
                ax.plot(tip[:, h], tip[:, v], color=colour, lw=0.8, alpha=0.7)
        ax.set_title(title, fontsize="small")
        ax.set_xlabel(f"{'xyz'[h]} (m)")
        ax.set_ylabel(f"{'xyz'[v]} (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    figure.suptitle(f"{TASKS[task]}: robot paths (green success, red failure; dashed workspace)")
    figure.savefig(path, dpi=90)
    return path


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
