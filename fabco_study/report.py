"""The study's results (``results.json``), figures (PNG) and report (``report.md``).

Everything is read back from the finished cells' JSON (and the rollouts' ``paths.npz``), so a
report can be rebuilt at any time. Tests:

- success rates: two-sided Fisher's exact test on the 2x2 table of successes and failures of
  two methods (``scipy.stats.fisher_exact``); the paper's tables say "pairwise t-test" in the
  caption and "Wald test" in the text, both approximations that break down at rates of 0 or
  100 % and a few dozen trials, where Fisher's test is exact;
- Hausdorff and DTW distances: Welch's two-sample t-test (``scipy.stats.ttest_ind`` with
  ``equal_var=False``), the paper's "pairwise t-test" without assuming equal variances.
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
from scipy import stats

from fabco_envs.robot import RobotLimits
from fabco_envs.scene import draw_scene
from fabco_envs.tasks import task_spec
from fabco_study.cells import Cell, read_result
from fabco_study.config import FEEDBACK_CONDITIONS, TASKS, StudyConfig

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
def pairwise_fisher(
    counts: Mapping[str, tuple[int, int]], alpha: float = ALPHA
) -> dict[str, dict[str, dict[str, Any]]]:
    """Two-sided Fisher's exact test for every ordered pair of methods.

    Args:
        counts: method -> (successes, trials).
        alpha: significance level.

    Returns:
        ``result[a][b]`` for a != b: ``p`` (two-sided), ``sign`` (``+`` when a's success rate
        is higher than b's, ``-`` lower, ``=`` equal) and ``significant`` (p < alpha).
    """
    for name, (successes, trials) in counts.items():
        if not 0 <= successes <= trials:
            raise ValueError(f"{name}: need 0 <= successes <= trials, got {successes}/{trials}")
    result: dict[str, dict[str, dict[str, Any]]] = {a: {} for a in counts}
    for a, (sa, na) in counts.items():
        for b, (sb, nb) in counts.items():
            if a == b:
                continue
            p = 1.0 if na == 0 or nb == 0 else stats.fisher_exact([[sa, na - sa], [sb, nb - sb]])[1]
            ra, rb = (sa / na if na else 0.0), (sb / nb if nb else 0.0)
            sign = "+" if ra > rb else "-" if ra < rb else "="
            result[a][b] = {"p": float(p), "sign": sign, "significant": bool(p < alpha)}
    return result


def welch_p(a: Sequence[float], b: Sequence[float]) -> float | None:
    """Two-sided p of Welch's t-test between samples a and b; None when either has fewer than
    two values or both are constant."""
    if len(a) < 2 or len(b) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return None
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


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


def _sessions(config: StudyConfig, root: Path, task: str) -> dict[str, list[list[dict]]]:
    """Condition -> per subject, the facts of each demonstration."""
    sessions: dict[str, list[list[dict]]] = {c: [] for c in CONDITION_ORDER}
    for subject, condition in config.subject_conditions().items():
        for session in ("none", condition):
            result = read_result(Cell("sessions", task, subject, session), root)
            sessions[session].append(result["demonstrations"])
    return {c: s for c, s in sessions.items() if s}


def _per_index(sessions: list[list[dict]], key: str) -> dict[str, list[float | None]]:
    """Mean and sd over subjects of ``key`` at each demonstration index."""
    length = max(len(s) for s in sessions)
    columns = [[s[i][key] for s in sessions if i < len(s)] for i in range(length)]
    return {
        "mean": [float(np.mean(c)) for c in columns],
        "sd": [float(np.std(c, ddof=1)) if len(c) > 1 else None for c in columns],
    }


def collect_results(config: StudyConfig, root: str | Path) -> dict[str, Any]:
    """The study's results (what ``results.json`` holds), from the finished cells."""
    root = Path(root)
    tasks: dict[str, Any] = {}
    for task in config.tasks:
        methods = _method_rollouts(config, root, task)
        success = {
            m: _rate(r) | {"paper_pc_success": PAPER_SUCCESS[task][m]} for m, r in methods.items()
        }
        pairwise = pairwise_fisher({m: (s["successes"], s["trials"]) for m, s in success.items()})
        fpl: dict[str, Any] = {}
        for group, conditions in FPL_GROUPS.items():
            rows = {}
            for data, (with_fpl, without) in FPL_VARIANTS.items():
                a = _evaluations(config, root, task, with_fpl, conditions)
                b = _evaluations(config, root, task, without, conditions)
                if not a:
                    continue
                ra, rb = _rate(a), _rate(b)
                rows[data] = {
                    "fabco": ra,
                    "fabco-no-fpl": rb,
                    "fisher_p": pairwise_fisher(
                        {"a": (ra["successes"], ra["trials"]), "b": (rb["successes"], rb["trials"])}
                    )["a"]["b"]["p"],
                    "hausdorff_welch_p": welch_p(
                        [e["hausdorff"] for e in a if e["hausdorff"] is not None],
                        [e["hausdorff"] for e in b if e["hausdorff"] is not None],
                    ),
                    "paper_pc_success": PAPER_FPL[task][data],
                }
            if rows:
                fpl[group] = rows
        sessions = _sessions(config, root, task)
        dtw = {c: [d["dtw"] for s in ss for d in s] for c, ss in sessions.items()}
        tasks[task] = {
            "env_id": TASKS[task],
            "success": success,
            "pairwise_fisher": pairwise,
            "fpl": fpl,
            "feasibility_per_demo": {c: _per_index(s, "mean_f") for c, s in sessions.items()},
            "speed_per_demo": {c: _per_index(s, "mean_speed") for c, s in sessions.items()},
            "demo_success": {
                c: _summary([float(d["success"]) for s in ss for d in s])
                for c, ss in sessions.items()
            },
            "dtw": {c: _summary(v) for c, v in dtw.items()},
            "dtw_welch_p": {
                f"{a} vs {b}": welch_p(dtw[a], dtw[b])
                for i, a in enumerate(dtw)
                for b in list(dtw)[i + 1 :]
            },
        }
    return {"config": config.to_dict(), "tasks": tasks}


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
    ax.boxplot([[d["dtw"] for s in sessions[c] for d in s] for c in names], tick_labels=names)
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


def _task_section(task: str, r: dict[str, Any], figures: dict[str, str]) -> list[str]:
    success, pairwise = r["success"], r["pairwise_fisher"]
    lines = [f"## {TASKS[task]}", "", "### Success rates of the learned policies", ""]
    lines += ["| method | simulation: % (successes/trials) | paper % |", "|---|---|---|"]
    for m, s in success.items():
        lines.append(
            f"| {LABELS[m]} | {_pc(s['pc_success'])} ({s['successes']}/{s['trials']}) "
            f"| {s['paper_pc_success']:.1f} |"
        )
    lines += [
        "",
        "Pairwise two-sided Fisher's exact tests on success counts: row vs column, `+`/`-`: "
        "the row's rate is higher/lower, `*`: p < 0.05, `n.s.`: not significant; in brackets "
        "the paper's verdict.",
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
            t = pairwise[a][b]
            ours = f"{t['sign']}*" if t["significant"] else "n.s."
            paper_sig = frozenset({a, b}) not in PAPER_NOT_SIGNIFICANT[task]
            paper_sign = "+" if PAPER_SUCCESS[task][a] > PAPER_SUCCESS[task][b] else "-"
            row.append(f"{ours} p={t['p']:.3g} ({paper_sign + '*' if paper_sig else 'n.s.'})")
        lines.append(f"| {LABELS[a]} | " + " | ".join(row) + " |")
    ours = {m: s["pc_success"] for m, s in success.items()}
    paper = {m: PAPER_SUCCESS[task][m] for m in success}
    lines += [
        "",
        f"- Order in the simulation: {_order(ours)}.",
        f"- Order in the paper: {_order(paper)}.",
    ]
    if "fabco-visuo-haptic" in success and "bco" in success:
        vh, bco = success["fabco-visuo-haptic"], success["bco"]
        verdict = (
            "reproduces the paper's direction"
            if vh["pc_success"] > bco["pc_success"]
            else "does NOT reproduce the paper's direction"
        )
        lines.append(
            f"- Headline: FABCO with visuo-haptic feedback {_pc(vh['pc_success'])} % vs BCO "
            f"{_pc(bco['pc_success'])} % (paper {PAPER_SUCCESS[task]['fabco-visuo-haptic']:.1f} "
            f"vs {PAPER_SUCCESS[task]['bco']:.1f}): the simulation {verdict} "
            f"(Fisher p = {pairwise['fabco-visuo-haptic']['bco']['p']:.3g})."
        )
    lines += ["", "Failure reasons of the rollouts:", ""]
    for m, s in success.items():
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items())) or "none"
        lines.append(f"- {LABELS[m]}: {reasons}")
    lines += ["", "### Feasibility-aware policy learning (FPL): first half vs full data", ""]
    if not r["fpl"]:
        lines.append("No visuo-haptic or feedback subjects in this study: no ablation.")
    for group, rows in r["fpl"].items():
        lines += [
            f"Subjects: {group}{' (as in the paper)' if group == 'visuo-haptic' else ''}.",
            "",
            "| data | FABCO % | FABCO w/o FPL % | Fisher p | paper FABCO / w/o FPL % "
            "| Hausdorff FABCO (mm) | Hausdorff w/o FPL (mm) | Welch p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for data, row in rows.items():
            a, b = row["fabco"], row["fabco-no-fpl"]
            pa, pb = row["paper_pc_success"]
            lines.append(
                f"| {data} | {_pc(a['pc_success'])} ({a['successes']}/{a['trials']}) "
                f"| {_pc(b['pc_success'])} ({b['successes']}/{b['trials']}) "
                f"| {_p(row['fisher_p'])} "
                f"| {pa:.1f} / {pb:.1f} | {_mean_sd(a['hausdorff'], 1000)} "
                f"| {_mean_sd(b['hausdorff'], 1000)} | {_p(row['hausdorff_welch_p'])} |"
            )
        lines.append("")
    lines += [
        "Paper: FPL raises first-half success (significant in both tasks), makes no significant "
        "difference with full data, and gives significantly smaller Hausdorff distances in both "
        "conditions (a figure; no numbers in the text).",
        "",
        "### Hausdorff distance of the robot paths to the demonstrations (mm)",
        "",
        "| method | Hausdorff (mm), mean ± sd |",
        "|---|---|",
    ]
    for m, s in success.items():
        lines.append(f"| {LABELS[m]} | {_mean_sd(s['hausdorff'], 1000)} |")
    lines += ["", "### Demonstrations", ""]
    lines += [
        "| condition | mean f_t, first demo | mean f_t, last demo | demos successful (%) "
        "| DTW to mean motion (m) |",
        "|---|---|---|---|---|",
    ]
    for c, series in r["feasibility_per_demo"].items():
        lines.append(
            f"| {c} | {series['mean'][0]:.3f} | {series['mean'][-1]:.3f} "
            f"| {_mean_sd(r['demo_success'][c], 100)} | {_mean_sd(r['dtw'][c], 1, 3)} |"
        )
    tests = ", ".join(f"{k}: {_p(p)}" for k, p in r["dtw_welch_p"].items())
    lines += [
        "",
        f"DTW (Welch's t-test p): {tests}.",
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


def write_report(config: StudyConfig, root: str | Path) -> Path:
    """Write ``results.json``, the figures and ``report.md`` under ``root/report``; return the
    path of ``report.md``."""
    root = Path(root)
    out = root / REPORT_DIR
    out.mkdir(parents=True, exist_ok=True)
    results = collect_results(config, root)
    limit = RobotLimits().max_linear_speed
    lines = [
        "# FABCO study in simulation",
        "",
        f"{config.subjects} simulated subjects (subject k: condition "
        f"{', '.join(f'{i}: {c}' for i, c in enumerate(FEEDBACK_CONDITIONS))} for k mod 3), "
        "each doing a No FB session, then the assigned feedback session; demonstrations per "
        f"session {config.demonstrations}, rollouts per policy {config.rollouts}, dynamics "
        f"{config.dynamics_episodes} robot episodes / {config.dynamics_epochs} epochs, policy "
        f"epochs {config.policy_epochs or 'default'}, seed {config.seed}.",
        "",
    ]
    if config.budget() != StudyConfig().budget() or config.subjects != 15:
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
    lines += [
        "## Methods of the tables",
        "",
        "- Success: each policy's rollouts on the simulated robot (`evaluate_policy`); a rate "
        "pools every rollout of every subject of a method. A FABCO policy that FPL could not "
        "train (every selected step below the thresholds) counts its rollouts as failures "
        "(`no_policy`).",
        "- Pairwise tests: two-sided Fisher's exact test on success counts "
        "(`scipy.stats.fisher_exact`); the paper reports pairwise t-/Wald tests.",
        "- Hausdorff: exact symmetric Hausdorff distance between a rollout's tip path and all "
        "demonstrations of the session its policy learnt from; Welch's t-test.",
        "- DTW: exact DTW (`fabco_envs.metrics.dtw_distance`) between each demonstration and "
        "the session's mean motion, both resampled uniformly in time to 200 points; Welch's "
        "t-test.",
        "",
    ]
    (out / "results.json").write_text(json.dumps(results, indent=2))
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
