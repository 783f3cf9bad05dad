"""The study's results from its cells: success rates, per-subject tables, the
within-subject comparisons and whether the headline can be decided."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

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


def demonstration_sessions(
    config: StudyConfig, root: Path, task: str
) -> dict[str, dict[int, list[dict]]]:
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
        sessions = demonstration_sessions(config, root, task)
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
