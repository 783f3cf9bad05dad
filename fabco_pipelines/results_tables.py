"""Tables in the README and ``docs/`` generated from the committed JSON under ``results/``.

A markdown file holds a generated table between two markers::

    <!-- results-table: NAME -->
    ...the table, written by this module...
    <!-- end results-table -->

``NAME`` is one of :data:`TABLES`, each a function of the JSON files it reads. ``python -m
fabco_pipelines.results_tables`` rewrites every such block in ``README.md`` and ``docs/``;
``--check`` changes nothing and exits 1 naming each block that differs from what its JSON
gives (the test suite runs it), so a figure cannot go stale by hand.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

from fabco_envs.tasks import current_task_id
from fabco_pipelines.provenance import REPO

RESULTS = REPO / "results"
BLOCK = re.compile(
    r"(<!-- results-table: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end results-table -->)",
    re.DOTALL,
)


def _current(task: str) -> str:
    """The id a task has now (results saved before a rename name the old one)."""
    return current_task_id(task, warn=False)


def _load(name: str) -> dict:
    return json.loads((RESULTS / name).read_text())


def _pct(successes: int, total: int) -> str:
    return f"{100 * successes / total:.0f} % ({successes}/{total})"


def corner_families() -> str:
    """Per robot and recording: success over the corner grid, its lowest cell, the largest
    final distance from the goal's axis."""
    lines = [
        "| robot | recording | trainer | cells | success | lowest cell | largest off-axis (mm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for robot, name in (("v0 (tool point)", "corner_families_v0.json"),
                        ("v1 (arm)", "corner_families_v1.json")):  # fmt: skip
        data = _load(name)
        for key in data["summary"]:
            recording, variant = key.split("/")
            cells = [
                c for c in data["cells"] if (c["recording"], c["variant"]) == (recording, variant)
            ]
            successes = sum(c["successes"] for c in cells)
            total = sum(c["rollouts"] for c in cells)
            lowest = min(cells, key=lambda c: c["successes"] / c["rollouts"])
            lines.append(
                f"| {robot} | {recording} | {variant} | {len(cells)} | {_pct(successes, total)} | "
                f"{lowest['successes']}/{lowest['rollouts']} | "
                f"{max(c['off_axis_mm_max'] for c in cells):.1f} |"
            )
    return "\n".join(lines)


def corner_ablation() -> str:
    """One part of the trainer changed at a time on some corner cells (v0), beside the
    default trainer on the same cells of the grid."""
    ablation = _load("corner_ablation_v0.json")["cells"]
    keys = {(c["height_m"], c["azimuth_deg"], c["corner"]) for c in ablation}
    default = [
        c for c in _load("corner_families_v0.json")["cells"]
        if (c["height_m"], c["azimuth_deg"], c["corner"]) in keys
        and (c["recording"], c["variant"]) == ("whole", "default")
    ]  # fmt: skip
    lines = [
        "| trainer | cells | success | off-axis mean (mm) | off-axis max (mm) |",
        "|---|---|---|---|---|",
    ]
    variants = ["default", *dict.fromkeys(c["variant"] for c in ablation)]
    for variant in variants:
        cells = (
            default if variant == "default" else [c for c in ablation if c["variant"] == variant]
        )
        successes = sum(c["successes"] for c in cells)
        total = sum(c["rollouts"] for c in cells)
        mean = sum(c["off_axis_mm_mean"] for c in cells) / len(cells)
        lines.append(
            f"| {variant} | {len(cells)} | {_pct(successes, total)} | {mean:.1f} | "
            f"{max(c['off_axis_mm_max'] for c in cells):.1f} |"
        )
    return "\n".join(lines)


def quick_study_recording() -> str:
    """The quick study before and after recordings kept the whole demonstration: per task
    and method, the mean success over the populations and each population's."""
    data = _load("quick_study_recording.json")
    lines = [
        "| task | method | " + " | ".join(data["runs"]) + " |",
        "|---|---|" + "---|" * len(data["runs"]),
    ]
    for task, methods in data["figures"].items():
        for method, runs in methods.items():
            cells = [
                f"{100 * runs[r]['mean']:.0f} % ("
                + ", ".join(f"{100 * v:.0f}" for v in runs[r]["per_seed"].values())
                + ")"
                for r in data["runs"]
            ]
            lines.append(f"| {_current(task)} | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fpl_study_feasibility() -> str:
    """FPL against no FPL in one population, before and after the one definition of
    feasible: per task, subjects' condition and data, the rollouts' successes."""
    data = _load("fpl_study_feasibility.json")
    runs = data["runs"]
    lines = [
        "| task | subjects | data | " + " | ".join(f"{r}: FPL | {r}: no FPL" for r in runs) + " |",
        "|---|---|---|" + "---|" * (2 * len(runs)),
    ]
    for task, conditions in data["figures"].items():
        for condition, by_data in conditions.items():
            for part, entries in by_data.items():
                cells = [
                    _pct(entries[r][m]["successes"], entries[r][m]["trials"])
                    for r in runs
                    for m in ("fpl", "no_fpl")
                ]
                row = f"| {_current(task)} | {condition} | {part} | "
                lines.append(row + " | ".join(cells) + " |")
    return "\n".join(lines)


def sanity_recording() -> str:
    """The sanity check (feasible scripted demonstrations) before and after: success and
    Hausdorff distance per task."""
    data = _load("sanity_recording.json")
    lines = [
        "| task | " + " | ".join(data["runs"]) + " |",
        "|---|" + "---|" * len(data["runs"]),
    ]
    for task, runs in data["figures"].items():
        cells = [
            f"{runs[r]['pc_success']:.0f} %, {runs[r]['mean_hausdorff_mm']:.1f} mm"
            for r in data["runs"]
        ]
        lines.append(f"| {_current(task)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def executed_motions() -> str:
    """Per task and pose noise: the env's verdicts and the estimator's AUROC per kind of
    executed motion (the kind's motions the robot could not do against the kind's own
    followed motions, and against every followed motion), the medians of the followed
    translations' and rotations' scores, the families' weight-1 share and the lowest held-out
    AUROC at 0.3 mm."""
    data = _load("executed_motions.json")
    kinds = ("translation", "rotation", "workspace_exit")
    lines = [
        "| task | poses | "
        + " | ".join(f"{k.replace('_', ' ')}: followed, AUROC own / all" for k in kinds)
        + " | all: AUROC | followed: median score, translation / rotation "
        "| families: weight 1 | held-out sets: lowest AUROC |",
        "|---|---|" + "---|" * (len(kinds) + 4),
    ]
    for task, result in data["tasks"].items():
        for variant, figures in result["executed_motions"].items():
            noisy = variant == "noisy"
            cells = [
                f"{figures[k]['followed']}/{figures[k]['motions']}, "
                + " / ".join(
                    "-" if figures[k][a] is None else f"{figures[k][a]:.3f}"
                    for a in ("auroc_within", "auroc")
                )
                for k in kinds
            ]
            held = [v for v in result["held_out_auroc_noisy"].values() if v is not None]
            weight = f"{100 * result['families_weight_one_share']['all']:.1f} %"
            medians = " / ".join(
                f"{figures[k]['median_score_followed']:.2f}" for k in ("translation", "rotation")
            )
            lines.append(
                f"| {_current(task)} | {'0.3 mm noise' if noisy else 'exact'} | "
                + " | ".join(cells)
                + f" | {figures['auroc']:.3f} | {medians} | {weight if noisy else '-'} | "
                + (f"{min(held):.3f} |" if noisy and held else "- |")
            )
    return "\n".join(lines)


ARM_ESTIMATORS = ("paper", "fabco", "kinematic")
ARM_SETS = {
    "overspeed_2x": "2x speed",
    "past_reach_50mm": "50 mm past reach",
    "unreachable_orientation": "unreachable orientation",
    "singular_fast": "fast near singularity",
    "joint_limit": "joint past limit",
}
"""The arm's infeasible held-out sets (:mod:`fabco_dynamics.arm_sets`) and their names."""
ARM_REPLICATES = tuple(
    f"arm_feasibility{'' if seed == 0 else f'_seed{seed}'}.json" for seed in range(3)
)


def _arm_cell(entry: dict) -> str:
    return f"{entry['auroc']:.3f} ({entry['median_f']:.2f})" if entry.get("steps") else "-"


def _feasible_cell(entry: dict) -> str:
    return (
        f"{entry['median_f']:.3f} / {1 - entry['weight_one_share']:.1%} / "
        f"{entry['vibration_share']:.1%}"
    )


def arm_targets(results: dict, size: int = 20) -> str:
    """The arm's held-out sets at ``size`` passive references (``results``: the ``tasks`` of
    a ``benchmarks/arm_feasibility.py`` JSON): per set and task, each estimator's AUROC
    against the feasible set (median f_t in brackets), and the feasible set's median f_t,
    weight-0 and vibration shares."""
    columns = [(t, e) for t in results for e in reversed(ARM_ESTIMATORS)]
    lines = [
        f"| {size} references | " + " | ".join(f"{t}: {e}" for t, e in columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    figures = {t: results[t]["passive"][str(size)]["estimators"] for t in results}
    lines.append(
        "| feasible: median f_t / weight 0 / vibration | "
        + " | ".join(_feasible_cell(figures[t][e]["feasible"]) for t, e in columns)
        + " |"
    )
    for name, label in ARM_SETS.items():
        cells = [_arm_cell(figures[t][e][name]) for t, e in columns]
        lines.append(f"| {label}: AUROC (median f_t) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def arm_data_efficiency(results: dict) -> str:
    """Per task, data mode and N: the feasible set's figures and each infeasible set's AUROC
    (median f_t) per estimator, and the FDM's held-out next-pose error."""
    lines = [
        "| task | data | N | estimator | feasible: median f_t / weight 0 / vibration | "
        + " | ".join(f"{v}: AUROC (median f_t)" for v in ARM_SETS.values())
        + " | FDM MAE x/y/z (mm) |",
        "|" + "---|" * (6 + len(ARM_SETS)),
    ]
    for task, runs in results.items():
        for mode, by_size in runs.items():
            for size in sorted(by_size, key=int):
                result = by_size[size]
                mae = "/".join(f"{v:.2f}" for v in result["fdm_next_pose_mae_mm"])
                for estimator in ARM_ESTIMATORS:
                    figures = result["estimators"][estimator]
                    cells = [_arm_cell(figures[n]) for n in ARM_SETS]
                    lines.append(
                        f"| {_current(task)} | {mode} | {size} | {estimator} | "
                        f"{_feasible_cell(figures['feasible'])} | "
                        + " | ".join(cells)
                        + f" | {mae} |"
                    )
    return "\n".join(lines)


def _lowest_auroc(figures: dict) -> float:
    return min(figures[s]["auroc"] for s in ARM_SETS if "auroc" in figures[s])


def arm_summary(results: dict) -> str:
    """Per data mode and N: each estimator's lowest AUROC over the infeasible sets, the
    feasible steps at weight 0 (fabco, kinematic) and the FDM's error, per task."""
    tasks = list(results)
    header = "| data | N | " + " | ".join(
        f"{t}: lowest AUROC paper / fabco / kinematic | {t}: feasible weight 0, fabco / "
        f"kinematic | {t}: FDM MAE (mm)"
        for t in tasks
    )
    lines = [header + " |", "|" + "---|" * (2 + 3 * len(tasks))]
    modes = sorted({m for t in tasks for m in results[t]}, key=["passive", "active"].index)
    for mode in modes:
        for size in sorted({int(n) for t in tasks for n in results[t].get(mode, {})}):
            cells = []
            for task in tasks:
                result = results[task].get(mode, {}).get(str(size))
                if result is None:
                    cells += ["-", "-", "-"]
                    continue
                figures = result["estimators"]
                mae = sum(result["fdm_next_pose_mae_mm"]) / len(result["fdm_next_pose_mae_mm"])
                cells += [
                    " / ".join(f"{_lowest_auroc(figures[e]):.3f}" for e in ARM_ESTIMATORS),
                    " / ".join(
                        f"{1 - figures[e]['feasible']['weight_one_share']:.1%}"
                        for e in ("fabco", "kinematic")
                    ),
                    f"{mae:.2f}",
                ]
            lines.append(f"| {mode} | {size} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def arm_replicates(runs: dict[str, dict], few: int = 20, many: int = 200) -> str:
    """Per replicate (``runs``: name -> the ``tasks`` of a saved JSON, one per ``--seed``)
    and task: the kinematic estimator with ``few`` passive references against ``fabco``
    with ``many``: the feasible set's median f_t, weight-0 and vibration shares, and the
    lowest AUROC over the infeasible sets."""
    lines = [
        f"| run | task | feasible median f_t: kinematic@{few} / fabco@{many} | weight 0 | "
        f"vibration | lowest AUROC: kinematic@{few} / fabco@{many} |",
        "|---|---|---|---|---|---|",
    ]
    for run, results in runs.items():
        for task, modes in results.items():
            passive = modes.get("passive", {})
            if str(few) not in passive or str(many) not in passive:
                continue
            pair = [
                passive[str(few)]["estimators"]["kinematic"],
                passive[str(many)]["estimators"]["fabco"],
            ]
            feasible = [p["feasible"] for p in pair]
            columns = (
                ("{:.3f}", [f["median_f"] for f in feasible]),
                ("{:.1%}", [1 - f["weight_one_share"] for f in feasible]),
                ("{:.1%}", [f["vibration_share"] for f in feasible]),
                ("{:.3f}", [_lowest_auroc(p) for p in pair]),
            )
            lines.append(
                f"| {run} | {_current(task)} | "
                + " | ".join(" / ".join(fmt.format(v) for v in values) for fmt, values in columns)
                + " |"
            )
    return "\n".join(lines)


def arm_families() -> str:
    """Feasible demonstration families on the arm: per family, both estimators' median f_t,
    weight-0 and vibration shares and lowest f_t, and the steps the arm's controller cannot
    make (a joint over 1.2x its speed limit)."""
    data = _load("arm_families.json")["families"]
    lines = [
        "| task | family | steps | kinematic: median f_t / weight 0 / vibration / lowest f_t "
        "| fabco: the same | controller over 1.2x |",
        "|---|---|---|---|---|---|",
    ]
    for key, figures in data.items():
        task, name = key.split("/", 1)
        cells = [
            "{median_f:.3f} / {weight0:.1%} / {vibration_share:.1%} / {min_f:.2f}".format(
                **figures[e]
            )
            for e in ("kinematic", "fabco")
        ]
        lines.append(
            f"| {_current(task)} | `{name}` | {figures['steps']:,} | {cells[0]} | {cells[1]} | "
            f"{figures['controller_over_speed']} |"
        )
    return "\n".join(lines)


STUDIES = {
    "v1 (arm)": "v1",
    "v0 (tool point)": "v0",
    "v1, paper-faithful": "v1_paper",
    "v0, paper-faithful": "v0_paper",
}
"""The committed full studies (``results/study/<folder>/report/results.json``) and their
names in the study table."""
STUDY_METHODS = {
    "fabco-visuo-haptic": "visuo-haptic",
    "fabco-haptic": "haptic",
    "fabco-visual": "visual",
    "bco": "BCO",
}


def _means(by_key: dict, scale: float = 100, fmt: str = "{:.0f}") -> dict[str, str]:
    return {k: fmt.format(scale * v["mean"]) for k, v in by_key.items() if isinstance(v, dict)}


def _study_figure(claim: str, figures: dict) -> str:
    """The simulation's figure beside one verdict of the paper's claims."""
    success = _means(figures["success"])
    fpl = figures["fpl_visuo_haptic"]
    feedback = ("visual", "haptic", "visuo-haptic")
    if claim.startswith("feedback raises the feasibility"):
        f = figures["last_demo_feasibility"]
        arms = [f[c]["mean"] for c in feedback]
        return f"No FB {f['none']['mean']:.2f}, feedback {min(arms):.2f}-{max(arms):.2f}"
    if claim.startswith("with feedback the tracing speed"):
        v = figures["last_demo_speed"]
        arms = [v[c]["mean"] for c in feedback]
        return f"No FB {v['none']['mean']:.2f} m/s, feedback {min(arms):.2f}-{max(arms):.2f}"
    if claim.startswith("FABCO with visuo-haptic feedback succeeds"):
        head = figures["headline"]
        return (
            f"{success['fabco-visuo-haptic']} vs {success['bco']} %, p < 0.05 in "
            f"{head['seeds_significant']} of {head['seeds']} seed{'s' if head['seeds'] > 1 else ''}"
        )
    if claim.startswith("every FABCO feedback arm"):
        return ", ".join(f"{label} {success[m]}" for m, label in STUDY_METHODS.items()) + " %"
    if claim.startswith("order of the feedback arms"):
        arms = [m for m in STUDY_METHODS if m != "bco"]
        ranked = sorted(arms, key=lambda m: -figures["success"][m]["mean"])
        return " > ".join(STUDY_METHODS[m] for m in ranked)
    if claim.startswith("haptic feedback makes demonstrations more variable"):
        dtw = figures["dtw"]
        return f"haptic {dtw['haptic']['mean']:.2f} vs visual {dtw['visual']['mean']:.2f} m"
    if claim.startswith("FPL raises success on the first half"):
        part = _means(fpl["first-half"])
        return f"{part['fabco']} vs {part['fabco-no-fpl']} %"
    if claim.startswith("with the full data FPL"):
        part = _means(fpl["full"])
        return f"{part['fabco']} vs {part['fabco-no-fpl']} %"
    if claim.startswith("FPL gives robot paths closer"):
        change = [1000 * fpl[p]["hausdorff_difference"]["mean"] for p in ("first-half", "full")]
        return f"FPL - no FPL, first half {change[0]:+.1f} mm, full {change[1]:+.1f} mm"
    return ""


def study_against_paper() -> str:
    """Each claim of the paper the study checks, per task: the paper's figure, and per
    committed study its verdict (over its seeds) beside the simulation's figure (means over
    the seeds)."""
    studies = {n: _load(f"study/{folder}/report/results.json") for n, folder in STUDIES.items()}
    lines = [
        "| task | the paper's claim | paper | "
        + " | ".join(
            f"{name} (seed{'s' if len(d['seeds']) > 1 else ''} "
            + ", ".join(map(str, d["seeds"]))
            + ")"
            for name, d in studies.items()
        )
        + " |",
        "|---|---|---|" + "---|" * len(studies),
    ]
    first = next(iter(studies.values()))
    for verdict in first["verdicts"]:
        base = verdict["task"].removesuffix("_arm")
        cells = []
        for data in studies.values():
            match = next(
                v
                for v in data["verdicts"]
                if v["claim"] == verdict["claim"] and v["task"].removesuffix("_arm") == base
            )
            task = next((t for t in data["tasks"] if t.removesuffix("_arm") == base), None)
            figure = _study_figure(verdict["claim"], data["tasks"][task]) if task else ""
            cells.append(f"**{match['verdict']}**" + (f": {figure}" if figure else ""))
        lines.append(
            f"| {base} | {verdict['claim']} | {verdict['paper']} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


def hub_deadline() -> str:
    """Per command and failing Hub: wall time, when its error came, start-up, the time spent on
    the Hub against the budget, exit status and stderr lines; then the library's calls timed
    in-process."""
    data = _load("hub_deadline.json")
    deadline = data["deadline_s"]
    lines = [
        f"Timeouts {data['timeout_s']:g} s, wait budget {deadline:g} s.",
        "",
        "| command | Hub | wall (s) | error after (s) | start-up (s) | on the Hub (s) | "
        "within the budget | exit | stderr lines |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in data["runs"]:
        lines.append(
            f"| `{r['command']}` | {r['hub']} | {r['wall_s']:.1f} | {r['error_after_s']:.1f} | "
            f"{r['startup_s']:.1f} | {r['hub_wait_s']:.1f} | "
            f"{'yes' if r['within_deadline'] else 'no'} | {r['exit']} | {r['stderr_lines']} |"
        )
    lines += ["", "| library call | Hub | wall (s) | within the budget |", "|---|---|---|---|"]
    for r in data["in_process"]:
        lines.append(
            f"| `{r['call']}` | {r['hub']} | {r['wall_s']:.2f} | "
            f"{'yes' if r['within_deadline'] else 'no'} |"
        )
    return "\n".join(lines)


def ray_cluster() -> str:
    """The quick study on a two-node Ray cluster against the process executor: wall times,
    cells, and whether their results agree."""
    data = _load("ray_cluster.json")
    return "\n".join(
        [
            "| study | Ray cluster | wall (s) | process executor, 2 workers, wall (s) | cells | "
            "same cells and files | floats within 1e-9 | largest relative difference |",
            "|---|---|---|---|---|---|---|---|",
            f"| `--quick --tasks {data['tasks']}` | {data['nodes']} nodes × "
            f"{data['cpus_per_node']} CPU | {data['ray_cluster_wall_s']:.0f} | "
            f"{data['process_workers_2_wall_s']:.0f} | {data['cells']} | "
            f"{'yes' if data['same_cells'] and data['same_files'] else 'no'} | "
            f"{'yes' if data['within_1e-9'] else 'no'} | "
            f"{data['largest_relative_difference']:.1e} |",
        ]
    )


def study_throughput(name: str, target_min: float) -> Callable[[], str]:
    """One population's wall time per stage, cells per second, summed and longest cell time,
    and the peak memory, from ``results/<name>``, against a target wall time (min)."""

    def table() -> str:
        data = _load(name)
        minutes = data["wall_s"] / 60
        verdict = (
            "met" if minutes <= target_min else f"missed, {minutes / target_min:.1f}x the target"
        )
        lines = [
            f"`--tasks {','.join(data['tasks'])}`, {data['budgets']} budgets, "
            f"{data['subjects']} subjects, {data['executor']} executor with "
            f"{data['workers']} workers: {data['cells']} cells in "
            f"{minutes:.1f} min (target <= {target_min:g} min: {verdict}); peak resident "
            f"memory {data['peak_rss_mib']['driver']:.0f} MiB (driver), "
            f"{data['peak_rss_mib']['largest_worker']:.0f} MiB (largest worker).",
            "",
            "| stage | cells | wall (s) | cells/s | cell time summed (s) | longest cell (s) |",
            "|---|---|---|---|---|---|",
        ]
        for stage, row in data["stages"].items():
            lines.append(
                f"| {stage} | {row['cells']} | {row['wall_s']:.0f} | {row['cells_per_s']:.2f} | "
                f"{row['cell_s_sum']:.0f} | {row['cell_s_max']:.1f} |"
            )
        return "\n".join(lines)

    return table


def study_profile(name: str) -> Callable[[], str]:
    """Per stage of a profiled population slice: the toolkit's functions most often on the
    stack (inclusive share of the stage's samples) and the functions most often at its top
    (self share), from ``results/<name>``. Shares only: a stage's wall time under the
    sampler is not a timing (``study_throughput`` measures those)."""

    def table() -> str:
        data = _load(name)
        lines = [
            f"`--tasks {','.join(data['tasks'])}`, subjects {data['subjects']} (and the "
            f"dynamics cells), {data['rate_hz']} samples/s.",
            "",
            "| stage | the toolkit's functions on the stack (inclusive) | "
            "at the top of the stack (self) |",
            "|---|---|---|",
        ]

        def listed(shares: dict[str, float], count: int) -> str:
            return "<br>".join(f"{v:.0%} `{k}`" for k, v in list(shares.items())[:count])

        for stage, entry in data["stages"].items():
            inclusive, own = listed(entry["inclusive"], 8), listed(entry["self"], 5)
            lines.append(f"| {stage} | {inclusive} | {own} |")
        return "\n".join(lines)

    return table


def env_step() -> str:
    """Per env and phase: the share of steps in contact, raw ``mj_step`` and env physics
    steps per second, their ratio against the version's target, and the time per control
    step, from ``results/env_step.json``."""
    data = _load("env_step.json")
    lines = [
        "| env | phase | contact | raw mj_step/s | env physics/s | ratio | target | ms/step |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for env_id, entry in data["envs"].items():
        target = data["targets"][entry["version"]]
        for phase, r in entry["phases"].items():
            met = "met" if r["ratio"] >= target else "missed"
            lines.append(
                f"| `{env_id}` | {phase} | {r['contact_share']:.0%} | {r['raw']:,.0f} | "
                f"{r['env']:,.0f} | {r['ratio']:.2f} | >= {target} ({met}) | {r['step_ms']:.3f} |"
            )
    return "\n".join(lines)


def episode_record_size() -> str:
    """Per dataset kind: the bytes of its data files with and without the ``fabco.episode``
    column, from ``results/episode_record_size.json``."""
    data = _load("episode_record_size.json")
    lines = [
        "| dataset | episodes | frames | bytes without the record | with it | ratio |",
        "|---|---|---|---|---|---|",
    ]
    for kind in ("robot", "demonstrations"):
        r = data[kind]
        lines.append(
            f"| {kind} | {data['episodes']} | {r['frames']:,} | {r['without_record']:,} | "
            f"{r['with_record']:,} | {r['ratio']:.3f} |"
        )
    return "\n".join(lines)


def lerobot_training_labels() -> str:
    """Per trainer: success, mean Hausdorff distance, failures and training time on the
    trainer's default labels (``train.py policy`` on the recording, ``lerobot-train`` on its
    ``fabco-dataset training-labels``), from ``results/lerobot_policies_training_labels.json``."""
    data = _load("lerobot_policies_training_labels.json")
    rollouts = int(data["args"]["rollouts"])
    lines = [
        "| policy | success | mean Hausdorff | failures | training |",
        "|---|---|---|---|---|",
    ]
    for row in data["rows"]:
        hausdorff = row["mean_hausdorff_mm"]
        failures = ", ".join(f"{k} {v}" for k, v in row["failures"].items()) or "-"
        lines.append(
            f"| {row['policy']} | {row['pc_success']:.0f} % "
            f"({round(row['pc_success'] * rollouts / 100)}/{rollouts}) | "
            f"{'-' if hausdorff is None else f'{hausdorff:.0f} mm'} | {failures} | "
            f"{row['train_s']:.0f} s |"
        )
    return "\n".join(lines)


def _arm(name: str = ARM_REPLICATES[0]) -> dict:
    return _load(name)["tasks"]


TABLES: dict[str, Callable[[], str]] = {
    "corner-families": corner_families,
    "corner-ablation": corner_ablation,
    "quick-study-recording": quick_study_recording,
    "sanity-recording": sanity_recording,
    "executed-motions": executed_motions,
    "fpl-study-feasibility": fpl_study_feasibility,
    "arm-targets": lambda: arm_targets(_arm()),
    "arm-summary": lambda: arm_summary(_arm()),
    "arm-data-efficiency": lambda: arm_data_efficiency(_arm()),
    "arm-replicates": lambda: arm_replicates(
        {f"seed {seed}": _arm(name) for seed, name in enumerate(ARM_REPLICATES)}
    ),
    "arm-families": arm_families,
    "study-against-paper": study_against_paper,
    "hub-deadline": hub_deadline,
    "ray-cluster": ray_cluster,
    "study-throughput-v0": study_throughput("study_throughput_v0.json", target_min=5),
    "study-throughput-v1": study_throughput("study_throughput_v1.json", target_min=10),
    "env-step": env_step,
    "episode-record-size": episode_record_size,
    "lerobot-training-labels": lerobot_training_labels,
    "study-profile-v0": study_profile("study_profile_v0.json"),
    "study-profile-v1": study_profile("study_profile_v1.json"),
}


def documents(repo: Path = REPO) -> list[Path]:
    """The markdown files that may hold generated tables: the README and ``docs/``."""
    return [repo / "README.md", *sorted((repo / "docs").rglob("*.md"))]


def render(text: str, where: str = "") -> str:
    """``text`` with every results-table block filled from its JSON; ``ValueError`` names an
    unknown table."""

    def fill(match: re.Match) -> str:
        name = match["name"]
        if name not in TABLES:
            raise ValueError(f"{where}: unknown results table {name!r} (one of {sorted(TABLES)})")
        return f"{match[1]}{TABLES[name]()}\n{match[4]}"

    return BLOCK.sub(fill, text)


def stale_blocks(paths: list[Path]) -> list[str]:
    """``path: table NAME`` for each block whose text differs from what its JSON gives."""
    stale = []
    for path in paths:
        text = path.read_text()
        fresh = render(text, str(path))
        for old, new in zip(BLOCK.finditer(text), BLOCK.finditer(fresh), strict=True):
            if old["body"] != new["body"]:
                stale.append(f"{path.relative_to(REPO)}: table {old['name']}")
    return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if stale")
    args = parser.parse_args(argv)
    paths = documents()
    try:
        stale = stale_blocks(paths)
    except (ValueError, OSError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.check:
        for entry in stale:
            print(f"stale: {entry} (python -m fabco_pipelines.results_tables)", file=sys.stderr)
        return 1 if stale else 0
    for path in paths:
        text = path.read_text()
        fresh = render(text, str(path))
        if fresh != text:
            path.write_text(fresh)
            print(f"wrote {path.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
