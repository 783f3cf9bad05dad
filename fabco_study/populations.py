"""One study over several populations: every seed a whole study, one report across them.

A study's ``--seed`` also draws its simulated people (``SubjectParams.draw``), so seeds
0 … n-1 are n independent populations from the same documented distributions (and n
independent robot-data recordings, trainings and rollouts). Each seed's study runs in its
own folder ``root/seed_<n>`` (resumable like any study, with its own report); this module
then reads their ``results.json`` and writes ``root/report/report.md`` and
``results.json``: every headline figure as the mean over seeds with its 95 % Student-t
interval (:func:`fabco_study.statistics.across_seeds`; the seed is the replicate here, the
subject within each seed), the per-seed values beside it, how many seeds give the
headline's direction and its significance, and each claim's verdict per seed with one
verdict across seeds by the rule of :mod:`fabco_study.verdicts`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fabco_study.config import FEEDBACK_CONDITIONS, TASKS, StudyConfig, paper_task
from fabco_study.report import REPORT_DIR, write_report
from fabco_study.results import ALPHA, LABELS, PAPER_FPL, PAPER_SUCCESS, headline_decidable
from fabco_study.runner import RAY_RETRIES, run_stages
from fabco_study.statistics import across_seeds
from fabco_study.verdicts import combine_verdicts

HEADLINE = ("fabco-visuo-haptic", "bco")
"""The paper's headline contrast: FABCO with visuo-haptic feedback against BCO."""


def seed_folder(root: str | Path, seed: int) -> Path:
    """The folder of population ``seed``'s study under ``root``."""
    return Path(root) / f"seed_{seed}"


def check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    """``seeds`` as a tuple, refusing an empty, negative or repeated list (one line)."""
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("seeds: give at least one seed")
    if min(seeds) < 0:
        raise ValueError(f"seeds must be >= 0, got {list(seeds)}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must not repeat, got {list(seeds)}")
    return seeds


def run_populations(
    config: StudyConfig,
    seeds: Sequence[int],
    root: str | Path,
    *,
    workers: int = 1,
    executor: str = "process",
    progress: bool = True,
    ray_address: str | None = None,
    retries: int = RAY_RETRIES,
) -> Path:
    """Run ``config``'s study for each of ``seeds`` (its ``seed`` replaced) in
    :func:`seed_folder`, write each seed's report, then the report across seeds; return the
    path of ``root/report/report.md``. Finished cells of every seed are reused. The runner's
    options are :func:`~fabco_study.runner.run_stages`'s."""
    seeds = check_seeds(seeds)
    for seed in seeds:
        one = dataclasses.replace(config, seed=seed)
        folder = seed_folder(root, seed)
        run_stages(
            one,
            folder,
            workers=workers,
            executor=executor,
            progress=progress,
            ray_address=ray_address,
            retries=retries,
        )
        write_report(one, folder)
    return write_population_report(config, seeds, root)


def _lookup(tree: Any, path: Sequence[str | int]) -> float | None:
    """``tree[path[0]][path[1]]…``, or None where a key is missing (a seed without that
    arm or ablation)."""
    for key in path:
        try:
            tree = tree[key]
        except (KeyError, IndexError, TypeError):
            return None
    return tree


FRACTION = (0.0, 1.0)
DIFFERENCE = (-1.0, 1.0)
"""The ranges of a success fraction (or f_t) and of a difference of two."""


def _figure(
    per_seed: dict[int, dict[str, Any]],
    *path: str | int,
    bounds: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """One figure per seed (at ``path`` in a task's results) and its mean across seeds (its
    interval cut to ``bounds``)."""
    values = {seed: _lookup(r, path) for seed, r in per_seed.items()}
    return {"per_seed": {str(s): v for s, v in values.items()}} | across_seeds(
        list(values.values()), bounds=bounds
    )


def collect_populations(results: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """The figures across seeds from each seed's ``results.json`` (seed -> results)."""
    tasks: dict[str, Any] = {}
    for task in next(iter(results.values()))["tasks"]:
        per_seed = {s: r["tasks"][task] for s, r in results.items() if task in r["tasks"]}
        methods = [m for m in LABELS if any(m in r["success"] for r in per_seed.values())]
        a, b = HEADLINE
        contrast = {s: _lookup(r, ("pairwise", "success", a, b)) for s, r in per_seed.items()}
        measured = {s: c for s, c in contrast.items() if c and c["difference"] is not None}
        vh = ("fpl", "visuo-haptic")
        conditions = ("none", *FEEDBACK_CONDITIONS)
        tasks[task] = {
            "env_id": TASKS[task],
            "success": {
                m: _figure(per_seed, "success", m, "success", "mean", bounds=FRACTION)
                for m in methods
            },
            "hausdorff": {m: _figure(per_seed, "success", m, "hausdorff", "mean") for m in methods},
            "paper_pc_success": {m: PAPER_SUCCESS[paper_task(task)][m] for m in methods},
            "headline": {
                "difference": _figure(
                    per_seed, "pairwise", "success", a, b, "difference", bounds=DIFFERENCE
                ),
                "p_per_seed": {str(s): c["p"] for s, c in measured.items()},
                "seeds_above": sum(c["difference"] > 0 for c in measured.values()),
                "seeds_significant": sum(
                    c["difference"] > 0 and c["p"] is not None and c["p"] < ALPHA
                    for c in measured.values()
                ),
                "seeds": len(measured),
            },
            "fpl_visuo_haptic": {
                data: {
                    "fabco": _figure(
                        per_seed, *vh, data, "fabco", "success", "mean", bounds=FRACTION
                    ),
                    "fabco-no-fpl": _figure(
                        per_seed, *vh, data, "fabco-no-fpl", "success", "mean", bounds=FRACTION
                    ),
                    "paired_difference": _figure(
                        per_seed, *vh, data, "success_paired", "difference", bounds=DIFFERENCE
                    ),
                    "hausdorff_difference": _figure(
                        per_seed, *vh, data, "hausdorff_paired", "difference"
                    ),
                    "paper_pc_success": PAPER_FPL[paper_task(task)][data],
                }
                for data in ("first-half", "full")
            },
            "last_demo_feasibility": {
                c: _figure(per_seed, "last_demo_feasibility", c, "mean", bounds=FRACTION)
                for c in conditions
            },
            "dtw": {c: _figure(per_seed, "dtw", c, "mean") for c in conditions},
            "last_demo_speed": {
                c: _figure(per_seed, "speed_per_demo", c, "mean", -1) for c in conditions
            },
            "mixed_outcome_share": _figure(
                per_seed, "within_policy", "mixed_outcome_share", bounds=FRACTION
            ),
        }
    return {"seeds": sorted(results), "tasks": tasks, "verdicts": _verdicts(results)}


def _verdicts(results: dict[int, dict[str, Any]]) -> list[dict[str, Any]]:
    """Each claim's verdict per seed and across seeds (:func:`combine_verdicts`: the verdict
    every seed gives, else partly)."""
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for seed, r in sorted(results.items()):
        for v in r["verdicts"]:
            key = (v["rq"], v["task"], v["claim"])
            row = rows.setdefault(
                key, {"rq": v["rq"], "task": v["task"], "claim": v["claim"], "paper": v["paper"]}
            )
            row.setdefault("per_seed", {})[str(seed)] = v["verdict"]
    for row in rows.values():
        row["verdict"] = combine_verdicts(list(row["per_seed"].values()))
    return list(rows.values())


def _num(x: float | None, scale: float, digits: int) -> str:
    return "–" if x is None else f"{scale * x:.{digits}f}"


def _cell(fig: dict[str, Any], scale: float = 100.0, digits: int = 0) -> str:
    """``mean [lo, hi]`` across seeds."""
    text = _num(fig["mean"], scale, digits)
    if fig.get("ci95"):
        lo, hi = fig["ci95"]
        text += f" [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]"
    return text


def _per_seed(fig: dict[str, Any], seeds: Sequence[int], scale: float, digits: int) -> str:
    return " / ".join(_num(fig["per_seed"].get(str(s)), scale, digits) for s in seeds)


def _table(
    title: str,
    rows: dict[str, dict[str, Any]],
    seeds: Sequence[int],
    scale: float,
    digits: int,
    paper: dict[str, float] | None = None,
) -> list[str]:
    head = f"| {title} | mean across seeds [95 % CI] | per seed ({' / '.join(map(str, seeds))}) |"
    lines = [head + (" paper |" if paper else ""), "|---|---|---|" + ("---|" if paper else "")]
    for name, fig in rows.items():
        line = (
            f"| {LABELS.get(name, name)} | {_cell(fig, scale, digits)} "
            f"| {_per_seed(fig, seeds, scale, digits)} |"
        )
        lines.append(line + (f" {paper[name]:.1f} |" if paper else ""))
    return lines


def write_population_report(config: StudyConfig, seeds: Sequence[int], root: str | Path) -> Path:
    """Read each seed's ``results.json`` and write ``root/report/results.json`` and
    ``report.md`` across seeds; return the report's path."""
    seeds = check_seeds(seeds)
    root = Path(root)
    results = {}
    for seed in seeds:
        path = seed_folder(root, seed) / REPORT_DIR / "results.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: seed {seed}'s study has no report yet")
        results[seed] = json.loads(path.read_text())
    summary = collect_populations(results) | {"config": config.to_dict() | {"seed": None}}
    out = root / REPORT_DIR
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        f"# FABCO study in simulation: {len(seeds)} population{'s' if len(seeds) > 1 else ''}",
        "",
    ]
    decidable, floor = headline_decidable(config)
    if not decidable:
        lines += [
            f"**No single population of this size can decide the paper's claims** (smallest "
            f"subject-level p {floor:.2g} ≥ {ALPHA}); the figures across seeds show how much "
            "its numbers move from one population to the next.",
            "",
        ]
    lines += [
        f"Seeds {', '.join(map(str, seeds))}: each a whole study (its own population of "
        f"{config.subjects} simulated subjects, robot data, dynamics models, policies and "
        "rollouts), configured as each seed's report says (`seed_<n>/report/report.md`). "
        "Every figure: the mean over seeds of the seed's subject-level figure, with its 95 % "
        "Student-t interval across seeds, and the per-seed values. The p-values are each "
        "seed's own subject-level tests.",
        "",
        "Configuration: "
        + ("**paper-faithful**" if config.paper_faithful else "the toolkit's defaults")
        + f"; subject model `{config.subject_model}`; design `{config.design}`.",
        "",
    ]
    seeds_sorted = sorted(seeds)
    for task, r in summary["tasks"].items():
        h = r["headline"]
        lines += [
            f"## {TASKS[task]}",
            "",
            f"**Headline** (FABCO with visuo-haptic feedback above BCO, mean subject-level "
            f"success): above in **{h['seeds_above']} of {h['seeds']}** seeds, significantly "
            f"(permutation p < {ALPHA}) in **{h['seeds_significant']} of {h['seeds']}**; "
            f"difference {_cell(h['difference'])} points across seeds; p per seed "
            + ", ".join(f"{s}: {p:.3g}" for s, p in h["p_per_seed"].items() if p is not None)
            + ".",
            "",
            *_table("success (%)", r["success"], seeds_sorted, 100.0, 0, r["paper_pc_success"]),
            "",
            *_table("Hausdorff (mm)", r["hausdorff"], seeds_sorted, 1000.0, 1),
            "",
            "FPL ablation, visuo-haptic subjects (success %, and paired FPL − no FPL):",
            "",
            "| data | FABCO | w/o FPL | paired Δ points | paired Δ Hausdorff mm | paper |",
            "|---|---|---|---|---|---|",
        ]
        for data, f in r["fpl_visuo_haptic"].items():
            pa, pb = f["paper_pc_success"]
            lines.append(
                f"| {data} | {_cell(f['fabco'])} | {_cell(f['fabco-no-fpl'])} "
                f"| {_cell(f['paired_difference'])} | {_cell(f['hausdorff_difference'], 1000, 1)} "
                f"| {pa:.1f} / {pb:.1f} |"
            )
        lines += [
            "",
            *_table(
                "last demonstration's mean f_t", r["last_demo_feasibility"], seeds_sorted, 1, 3
            ),
            "",
            *_table("DTW to the mean motion (m)", r["dtw"], seeds_sorted, 1, 3),
            "",
            *_table("last demonstration's speed (m/s)", r["last_demo_speed"], seeds_sorted, 1, 3),
            "",
            f"Policies whose rollouts had both successes and failures: "
            f"{_cell(r['mixed_outcome_share'])} % across seeds.",
            "",
        ]
    lines += [
        "## Verdicts on the paper's claims, per seed and across seeds",
        "",
        "Across seeds: **reproduced** only if every seed reproduces the claim, **not "
        "reproduced** only if every seed gives the opposite direction, otherwise **partly** "
        "(the rule of each seed's verdicts, `fabco_study.verdicts`).",
        "",
        "| RQ | task | claim | paper | per seed (" + " / ".join(map(str, seeds_sorted)) + ") "
        "| across seeds |",
        "|---|---|---|---|---|---|",
    ]
    for v in summary["verdicts"]:
        per = " / ".join(v["per_seed"].get(str(s), "–") for s in seeds_sorted)
        lines.append(
            f"| {v['rq']} | {v['task']} | {v['claim']} | {v['paper']} | {per} "
            f"| **{v['verdict']}** |"
        )
    lines += [
        "",
        "Per-seed reports: "
        + ", ".join(f"[seed {s}](../seed_{s}/report/report.md)" for s in seeds_sorted),
        "",
    ]
    (out / "results.json").write_text(json.dumps(summary, indent=2))
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
