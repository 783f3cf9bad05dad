"""The study runner: a tiny study end to end, resuming, the tests of the report, the CLI."""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from fabco_envs.tasks import task_spec
from fabco_study.cells import check_study_folder, study_cells
from fabco_study.cli import main
from fabco_study.config import (
    FEEDBACK_CONDITIONS,
    ROLLOUT_START_NOISE,
    TASKS,
    StudyConfig,
    assigned_condition,
    condition_order,
)
from fabco_study.populations import run_populations, seed_folder
from fabco_study.report import write_report
from fabco_study.results import collect_results, headline_decidable
from fabco_study.runner import run_stages
from fabco_study.verdicts import combine_verdicts

from support.studies import TINY_STUDY

TINY = TINY_STUDY


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory) -> tuple[Path, dict[str, int], Path]:
    """A tiny study, run once: its folder, the cells run per stage and report.md."""
    root = tmp_path_factory.mktemp("study")
    ran = run_stages(TINY, root, progress=False)
    return root, ran, write_report(TINY, root)


def test_subjects_spread_evenly_over_the_feedback_conditions():
    assert [assigned_condition(k) for k in range(6)] == [
        "visual",
        "haptic",
        "visuo-haptic",
    ] * 2
    cells = study_cells(StudyConfig.full())
    assert len(cells["sessions"]) == 2 * 15 * 2
    assert len(cells["policies"]) == len(cells["evaluations"]) == 2 * 15 * 5
    with pytest.raises(ValueError, match="unknown tasks"):
        StudyConfig(tasks=("cube",))


@pytest.mark.slow
def test_tiny_study_runs_end_to_end(tiny_study):
    root, ran, report = tiny_study
    assert ran == {"dynamics": 1, "sessions": 6, "policies": 15, "evaluations": 15}
    text = report.read_text()
    assert "permutation" in text and "90.0" in text and "76.0 / 32.0" in text
    assert "This sample cannot decide" in text.splitlines()[2]
    assert "for feedback and labels, the box-prior estimator (peg)" in text
    assert "## Verdicts on the paper's claims" in text and "not simulated" in text
    results = json.loads((report.parent / "results.json").read_text())
    peg = results["tasks"]["peg"]
    assert set(peg["success"]) == {"fabco-visuo-haptic", "fabco-haptic", "fabco-visual", "bco"}
    assert peg["success"]["bco"]["trials"] == 3 and peg["success"]["bco"]["paper_pc_success"] == 0.0
    assert set(peg["fpl"]) == {"visuo-haptic", "all feedback"}
    assert peg["success"]["bco"]["success"]["n"] == 3  # one outcome per subject
    assert set(peg["per_subject"]) == {"0", "1", "2"}
    assert {v["verdict"] for v in results["verdicts"]} <= {
        "reproduced",
        "partly",
        "not reproduced",
        "not simulated",
        "not measured",
    }
    assert len(peg["feasibility_per_demo"]["none"]["mean"]) == 2
    for name in ("feasibility_peg", "speed_peg", "dtw_peg", "paths_peg"):
        png = report.parent / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_a_second_run_recomputes_nothing(tiny_study):
    root, _, _ = tiny_study
    cells = sorted((root / "cells").rglob("*.json"))
    assert len(cells) == 37
    before = {p: p.stat().st_mtime_ns for p in cells}
    assert run_stages(TINY, root, workers=2, progress=False) == {
        "dynamics": 0,
        "sessions": 0,
        "policies": 0,
        "evaluations": 0,
    }
    assert {p: p.stat().st_mtime_ns for p in cells} == before
    # A finished study folder refuses another budget instead of mixing results.
    with pytest.raises(ValueError, match="another budget"):
        check_study_folder(StudyConfig(tasks=("peg",), subjects=3), root)


def test_a_folder_from_before_the_policy_settings_holds_what_it_used(tmp_path) -> None:
    former = dataclasses.replace(
        StudyConfig.quick(tasks=("peg",)), policy_history=0, policy_labels="idm"
    )
    check_study_folder(former, tmp_path)
    study = tmp_path / "study.json"
    saved = json.loads(study.read_text())
    del saved["budget"]["policy_labels"], saved["budget"]["policy_history"]
    study.write_text(json.dumps(saved))
    check_study_folder(former, tmp_path)  # without them: the pose alone, the IDM's labels
    with pytest.raises(ValueError, match="another budget"):
        check_study_folder(StudyConfig.quick(tasks=("peg",)), tmp_path)


def test_ray_executor_without_ray_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    status = main(["--quick", "--tasks", "peg", "--output-dir", str(tmp_path), "--executor", "ray"])
    assert status == 1  # a runtime failure (a missing extra), not a usage error
    assert "'ray' extra" in capsys.readouterr().err


@pytest.mark.slow
def test_duplicating_every_rollout_changes_no_statistic(tiny_study, tmp_path):
    """The statistics are per subject: a policy's rollouts counted twice change nothing."""
    root = tmp_path / "study"
    shutil.copytree(tiny_study[0], root)  # the shared study stays as it ran
    before = collect_results(TINY, root)
    for path in (root / "cells" / "evaluations").rglob("*.json"):
        data = json.loads(path.read_text())
        data["per_episode"] = data["per_episode"] * 2
        path.write_text(json.dumps(data))
    after = collect_results(TINY, root)
    peg_a, peg_b = before["tasks"]["peg"], after["tasks"]["peg"]
    assert peg_b["success"]["bco"]["trials"] == 2 * peg_a["success"]["bco"]["trials"]
    for key in ("pairwise", "paired_vs_bco", "per_subject"):
        assert peg_a[key] == peg_b[key]
    for group in peg_a["fpl"]:
        for data in peg_a["fpl"][group]:
            for test in ("success_paired", "hausdorff_paired"):
                assert peg_a["fpl"][group][data][test] == peg_b["fpl"][group][data][test]
    assert before["verdicts"] == after["verdicts"]


def test_only_a_large_enough_study_can_decide_the_headline():
    assert headline_decidable(StudyConfig.quick()) == (False, 0.25)
    decidable, floor = headline_decidable(StudyConfig.full())
    assert decidable and floor == pytest.approx(1 / 15504)


@pytest.mark.slow
def test_a_paper_faithful_study_uses_the_papers_estimator_and_no_augmentation(tmp_path):
    config = dataclasses.replace(TINY, subjects=1, paper_faithful=True)
    assert config.budget() != dataclasses.replace(config, paper_faithful=False).budget()
    run_stages(config, tmp_path, progress=False)
    sidecar = json.loads(
        (tmp_path / "sessions" / "peg" / "subject00-visual" / "meta" / "fabco.json").read_text()
    )
    entries = list(sidecar["episodes"].values())
    assert {e["estimator"] for e in entries} == {"paper"}
    assert {e["aggregation"] for e in entries} == {"mean"}
    policy = json.loads(
        (tmp_path / "cells" / "policies" / "peg" / "subject00-fabco.json").read_text()
    )
    assert policy["training"]["corrective_noise"] is None
    assert (policy["training"]["history"], policy["training"]["label_lead"]) == (0, 0.0)
    text = write_report(config, tmp_path).read_text()
    assert "**paper-faithful**" in text


def test_the_within_design_counterbalances_the_order_of_the_conditions():
    orders = [condition_order(k) for k in range(6)]
    assert all(sorted(o) == sorted(FEEDBACK_CONDITIONS) for o in orders)
    for position in range(3):  # each condition once at each position per 3 subjects
        assert sorted(o[position] for o in orders[:3]) == sorted(FEEDBACK_CONDITIONS)
    assert [o[0] for o in orders] == [assigned_condition(k) for k in range(6)]
    within = study_cells(dataclasses.replace(StudyConfig.full(), design="within"))
    between = study_cells(StudyConfig.full())
    assert len(within["sessions"]) == 2 * 15 * 4
    assert len(within["policies"]) == len(within["evaluations"]) == 2 * 15 * (5 + 2)
    # The between design's cells are the within design's first period, unchanged.
    assert {c.name for c in between["policies"]} <= {c.name for c in within["policies"]}
    with pytest.raises(ValueError, match="design"):
        StudyConfig(design="crossover")


@pytest.mark.slow
def test_a_tiny_within_study_compares_the_conditions_on_the_same_subjects(tmp_path):
    config = dataclasses.replace(TINY, design="within")
    ran = run_stages(config, tmp_path, progress=False)
    assert ran == {"dynamics": 1, "sessions": 12, "policies": 21, "evaluations": 21}
    later = json.loads(
        (tmp_path / "cells" / "sessions" / "peg" / "subject00-visuo-haptic.json").read_text()
    )
    assert later["period"] == 2 and later["order"] == ["visual", "haptic", "visuo-haptic"]
    text = write_report(config, tmp_path).read_text()
    assert "within-subject design" in text and "sign-flip" in text
    within = json.loads((tmp_path / "report" / "results.json").read_text())["tasks"]["peg"]
    within = within["within"]
    assert {g["success"]["n"] for g in within["success"].values()} == {3}
    assert within["paired"]["fabco-visuo-haptic vs bco"]["success"]["n"] == 3
    assert set(within["success_by_position"]) == {"0", "1", "2"}
    assert within["smallest_paired_p"] == 0.25


def test_rollouts_start_from_the_documented_wider_distribution():
    from fabco_policies.evaluation import evaluate_policy
    from fabco_policies.policy import ChunkingPolicy

    noise = StudyConfig().rollout_start_noise
    assert noise == ROLLOUT_START_NOISE == 0.004
    env_id = TASKS["peg"]
    start = task_spec(env_id).env_class.initial_pose[:3]
    info = evaluate_policy(ChunkingPolicy(task=env_id), env_id, 6, start_noise=noise)
    offsets = np.array([path[0] - start for path in info["paths"]])
    assert np.all(np.abs(offsets) <= noise + 1e-9)
    assert np.abs(offsets).max() > 0.002  # wider than the envs' default of 2 mm
    with pytest.raises(ValueError, match="rollout_start_noise"):
        StudyConfig(rollout_start_noise=0.01)


@pytest.mark.slow
def test_several_populations_give_one_report_across_seeds(tiny_study, tmp_path):
    root, _, _ = tiny_study
    shutil.copytree(root, seed_folder(tmp_path, 0))  # a finished seed is reused, not rerun
    report = run_populations(TINY, (0, 1), tmp_path, progress=False)
    summary = json.loads((report.parent / "results.json").read_text())
    seeds = {
        s: json.loads((seed_folder(tmp_path, s) / "report" / "results.json").read_text())
        for s in (0, 1)
    }
    assert summary["seeds"] == [0, 1]
    # Seed 1 is another population: its subject 0 demonstrates differently.
    subject = [seeds[s]["tasks"]["peg"]["per_subject"]["0"]["dtw_none"] for s in (0, 1)]
    assert subject[0] != subject[1]
    peg = summary["tasks"]["peg"]
    for method, figure in peg["success"].items():
        values = [seeds[s]["tasks"]["peg"]["success"][method]["success"]["mean"] for s in (0, 1)]
        assert figure["per_seed"] == {"0": values[0], "1": values[1]}
        assert figure["mean"] == pytest.approx(np.mean(values)) and figure["n"] == 2
    headline = peg["headline"]
    assert headline["seeds"] == 2 and 0 <= headline["seeds_significant"] <= headline["seeds_above"]
    for row in summary["verdicts"]:
        assert set(row["per_seed"]) == {"0", "1"}
        if row["verdict"] != "not simulated":
            assert row["verdict"] == combine_verdicts(list(row["per_seed"].values()))
    text = report.read_text()
    assert text.startswith("# FABCO study in simulation: 2 populations")
    assert "No single population of this size can decide" in text
    assert "seed_1/report/report.md" in text


def test_the_study_cli_refuses_seed_and_seeds_together(tmp_path, capsys):
    assert main(["--quick", "--seed", "1", "--seeds", "0,1", "--output-dir", str(tmp_path)]) == 2
    assert "not allowed with argument --seed" in capsys.readouterr().err
    assert main(["--quick", "--seeds", "0,0", "--output-dir", str(tmp_path)]) == 2
    assert "must not repeat" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing was started


def test_a_ray_address_needs_the_ray_executor(tmp_path, capsys):
    argv = ["--quick", "--output-dir", str(tmp_path), "--ray-address", "127.0.0.1:6379"]
    assert main(argv) == 2
    assert "--ray-address needs --executor ray" in capsys.readouterr().err
    assert not (tmp_path / "study.json").exists()
