"""A verdict for every claim of the paper, from a study's subject-level results.

The rules are fixed a priori, not fitted to any study's outcome, and are the same for every
claim with a direction: **reproduced** when the simulation shows the paper's direction and,
where the paper reports significance, a subject-level p < alpha; **partly** when it shows
the direction without the significance (or only some of the arms do); **not reproduced**
when it shows the opposite direction (or no arm does); **not simulated** for what the
simulation cannot answer (the workload and preference questionnaires, RQ2). A claim whose
data the study lacks (a task or arm it did not run) is **not measured**.
"""

from __future__ import annotations

from typing import Any

from fabco_envs.robot import RobotLimits
from fabco_study.config import paper_task

FEEDBACK_METHODS = ("fabco-visuo-haptic", "fabco-haptic", "fabco-visual")
PAPER_ORDER = {
    "peg": ("fabco-visuo-haptic", "fabco-visual", "fabco-haptic"),
    "circle": ("fabco-visuo-haptic", "fabco-haptic", "fabco-visual"),
}
"""The paper's order of the FABCO arms by success rate (peg 90 / 78 / 66, circle 88 / 80 /
60)."""


def _directional(difference: float | None, p: float | None, alpha: float, sign: int) -> str:
    if difference is None:
        return "not measured"
    if sign * difference <= 0:
        return "not reproduced"
    return "reproduced" if p is not None and p < alpha else "partly"


def combine_verdicts(verdicts: list[str]) -> str:
    """One verdict from several (arms of a claim, or seeds): not measured if any is, the
    verdict they share if all agree (reproduced, not reproduced, not simulated), else
    partly."""
    if not verdicts or "not measured" in verdicts:
        return "not measured"
    if len(set(verdicts)) == 1:
        return verdicts[0]
    return "partly"


def _fmt(x: float | None, scale: float = 100.0, unit: str = "", digits: int = 1) -> str:
    return "–" if x is None else f"{scale * x:+.{digits}f}{unit}"


def _p(p: float | None) -> str:
    return "–" if p is None else f"{p:.3g}"


def verdicts(results: dict[str, Any], alpha: float = 0.05) -> list[dict[str, str]]:
    """Rows ``{rq, task, claim, paper, simulation, verdict}`` for every claim of the paper."""
    rows: list[dict[str, str]] = []

    def add(rq: str, task: str, claim: str, paper: str, simulation: str, verdict: str) -> None:
        rows.append(
            {
                "rq": rq,
                "task": task,
                "claim": claim,
                "paper": paper,
                "simulation": simulation,
                "verdict": verdict,
            }
        )

    for task, r in results["tasks"].items():
        gains = r.get("feasibility_gain_vs_none", {})
        parts = [_directional(g["difference"], g["p"], alpha, +1) for g in gains.values()] or [
            "not measured"
        ]
        add(
            "RQ1",
            task,
            "feedback raises the feasibility of the demonstrations (last demo vs No FB)",
            "feasibility low without feedback, raised by every feedback method (figure)",
            "; ".join(
                f"{c}: Δf_t {_fmt(g['difference'], 1.0, digits=3)} (p {_p(g['p'])}, n {g['n']})"
                for c, g in gains.items()
            ),
            combine_verdicts(parts),
        )
        if paper_task(task) == "circle":
            limit = RobotLimits().max_linear_speed
            speeds = {c: s["mean"][-1] for c, s in r.get("speed_per_demo", {}).items()}
            feedback = [c for c in speeds if c != "none"]
            if "none" in speeds and feedback:
                within = [speeds[c] <= limit < speeds["none"] for c in feedback]
                slower = [speeds[c] < speeds["none"] for c in feedback]
                verdict = (
                    "reproduced" if all(within) else "partly" if all(slower) else "not reproduced"
                )
            else:
                verdict = "not measured"
            add(
                "RQ1",
                task,
                "with feedback the tracing speed stays within the robot's limit; without, it "
                "exceeds it",
                f"No FB above, feedback within the {limit} m/s limit (figure)",
                ", ".join(f"{c} {v:.3f} m/s" for c, v in speeds.items()),
                verdict,
            )
        pair = r["pairwise"]["success"]
        vh = pair.get("fabco-visuo-haptic", {}).get("bco")
        add(
            "RQ3",
            task,
            "FABCO with visuo-haptic feedback succeeds more often than BCO",
            {"peg": "90.0 vs 0.0 % (p < 0.05)", "circle": "88.0 vs 26.7 % (p < 0.05)"}[
                paper_task(task)
            ],
            "–"
            if vh is None
            else f"Δ success {_fmt(vh['difference'])} pp, 95 % CI "
            f"[{_fmt(vh['ci95'][0])}, {_fmt(vh['ci95'][1])}], p {_p(vh['p'])} "
            f"(subjects {vh['n'][0]} vs {vh['n'][1]})",
            "not measured" if vh is None else _directional(vh["difference"], vh["p"], alpha, +1),
        )
        arms = [pair.get(m, {}).get("bco") for m in FEEDBACK_METHODS]
        add(
            "RQ3",
            task,
            "every FABCO feedback arm succeeds more often than BCO",
            "all three significantly above BCO",
            "; ".join(
                f"{m.removeprefix('fabco-')}: {_fmt(a['difference'])} pp (p {_p(a['p'])})"
                for m, a in zip(FEEDBACK_METHODS, arms, strict=True)
                if a is not None
            ),
            combine_verdicts(
                [
                    "not measured"
                    if a is None
                    else _directional(a["difference"], a["p"], alpha, +1)
                    for a in arms
                ]
            ),
        )
        rates = {
            m: r["success"][m]["success"]["mean"] for m in FEEDBACK_METHODS if m in r["success"]
        }
        if len(rates) == 3:
            order = tuple(sorted(rates, key=lambda m: -rates[m]))
            verdict = (
                "reproduced"
                if order == PAPER_ORDER[paper_task(task)]
                else "partly"
                if order[0] == "fabco-visuo-haptic"
                else "not reproduced"
            )
        else:
            order, verdict = (), "not measured"
        add(
            "RQ3",
            task,
            "order of the feedback arms by success",
            " > ".join(m.removeprefix("fabco-") for m in PAPER_ORDER[paper_task(task)]),
            " > ".join(m.removeprefix("fabco-") for m in order) or "–",
            verdict,
        )
        between = r.get("dtw_between", {}).get("visual vs haptic")
        add(
            "RQ3",
            task,
            "haptic feedback makes demonstrations more variable (DTW) than visual feedback",
            "haptic DTW above visual (peg, figure; offered as why haptic policies fail more)",
            "–"
            if between is None or between["difference"] is None
            else f"visual − haptic DTW {between['difference']:+.3f} m, p {_p(between['p'])}",
            "not measured"
            if between is None
            else _directional(between["difference"], between["p"], alpha, -1),
        )
        fpl = r.get("fpl", {}).get("visuo-haptic", {})
        half = fpl.get("first-half")
        add(
            "RQ4",
            task,
            "FPL raises success on the first half of the visuo-haptic data",
            {"peg": "76.0 vs 32.0 % (p < 0.05)", "circle": "64.0 vs 36.0 % (p < 0.05)"}[
                paper_task(task)
            ],
            "–"
            if half is None
            else f"paired Δ {_fmt(half['success_paired']['difference'])} pp, "
            f"p {_p(half['success_paired']['p'])} (n {half['success_paired']['n']})",
            "not measured"
            if half is None
            else _directional(
                half["success_paired"]["difference"], half["success_paired"]["p"], alpha, +1
            ),
        )
        full = fpl.get("full")
        if full is None or full["success_paired"]["p"] is None:
            verdict = "not measured"
        else:
            verdict = "reproduced" if full["success_paired"]["p"] >= alpha else "not reproduced"
        add(
            "RQ4",
            task,
            "with the full data FPL makes no significant difference",
            {"peg": "90.0 vs 88.0 % (n.s.)", "circle": "88.0 vs 88.0 % (n.s.)"}[paper_task(task)],
            "–"
            if full is None
            else f"paired Δ {_fmt(full['success_paired']['difference'])} pp, "
            f"p {_p(full['success_paired']['p'])}",
            verdict,
        )
        parts = []
        texts = []
        for data in ("first-half", "full"):
            row = fpl.get(data)
            if row is None:
                parts.append("not measured")
                continue
            h = row["hausdorff_paired"]
            parts.append(_directional(h["difference"], h["p"], alpha, -1))
            texts.append(f"{data}: Δ {_fmt(h['difference'], 1000.0, ' mm')} (p {_p(h['p'])})")
        add(
            "RQ4",
            task,
            "FPL gives robot paths closer to the demonstrations (Hausdorff)",
            "significantly smaller with FPL, first half and full (figure)",
            "; ".join(texts) or "–",
            combine_verdicts(parts),
        )
    for claim in (
        "workload (NASA-TLX) per feedback method",
        "preferences: pose-level over overall view; haptic over visual feedback",
    ):
        add("RQ2", "both", claim, "questionnaires of 15 people", "–", "not simulated")
    return rows
