"""Where a study's cells run: inline, in a process pool, on a real local Ray cluster of two
nodes (connecting by address, cells that carry their files, no shared folder assumed). The
results are the same everywhere; a cell whose Ray worker dies is retried or named."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from fabco_study.cell_files import STUDY_MARKER, cell_inputs, pack, run_cell_detached, unpack
from fabco_study.cells import Cell
from fabco_study.runner import CellFailedError, run_stages

from support.studies import TINY_STUDY

ray = pytest.importorskip("ray", reason="the ray extra is not installed")
cluster_utils = pytest.importorskip("ray.cluster_utils")

pytestmark = pytest.mark.slow

CONFIG = dataclasses.replace(TINY_STUDY, subjects=1)
WALL_TIMES = {"elapsed_s", "timing_s", "train_time_s", "eval_s", "eval_ep_s"}
"""Keys of cell results that hold wall times, which differ from run to run."""


@pytest.fixture(scope="module")
def cluster():
    """A head node and a worker node on 127.0.0.1, one CPU each."""
    nodes = cluster_utils.Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False}
    )
    nodes.add_node(num_cpus=1)
    nodes.wait_for_nodes()
    yield nodes
    if ray.is_initialized():
        ray.shutdown()
    nodes.shutdown()


def _without_wall_times(tree: Any) -> Any:
    if isinstance(tree, dict):
        return {k: _without_wall_times(v) for k, v in tree.items() if k not in WALL_TIMES}
    if isinstance(tree, list):
        return [_without_wall_times(v) for v in tree]
    return tree


def _assert_close(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_close(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), f"{where}: {a} != {b}"
    else:
        assert a == b, where


def _results(root: Path) -> dict[str, Any]:
    return {
        path.relative_to(root).as_posix(): _without_wall_times(json.loads(path.read_text()))
        for path in sorted((root / "cells").rglob("*.json"))
    }


@pytest.fixture(scope="module")
def studies(cluster, tmp_path_factory) -> dict[str, Path]:
    """The same study run inline (one worker), in a pool of two drawing every cell's
    figures, and on the cluster (its address from ``RAY_ADDRESS``, as Ray users set it); the
    study folders by name."""
    root = tmp_path_factory.mktemp("executors")
    folders = {name: root / name for name in ("inline", "pool", "ray")}
    run_stages(CONFIG, folders["inline"], workers=1, progress=False)
    figures = dataclasses.replace(CONFIG, cell_figures=True)
    run_stages(figures, folders["pool"], workers=2, progress=False)
    with pytest.MonkeyPatch.context() as env:
        env.setenv("RAY_ADDRESS", cluster.address)
        ran = run_stages(CONFIG, folders["ray"], executor="ray", progress=False)
    assert ran == {"dynamics": 1, "sessions": 2, "policies": 5, "evaluations": 5}
    return folders


@pytest.mark.parametrize("executor", ["pool", "ray"])
def test_every_executor_gives_the_inline_results(studies, executor: str) -> None:
    """1 worker, 2 workers and a two-node Ray cluster: the same cells, files and numbers."""
    inline, other = studies["inline"], studies[executor]
    inline_results, results = _results(inline), _results(other)
    assert results.keys() == inline_results.keys()
    for name in inline_results:
        # Paths in the results name the driver's folder, not a worker's temporary one.
        text = json.dumps(results[name])
        assert STUDY_MARKER not in text and "fabco-cell-" not in text, name
        expected = json.dumps(inline_results[name]).replace(str(inline), str(other))
        _assert_close(results[name], json.loads(expected), name)
    files = {p.relative_to(other) for p in other.rglob("*") if p.is_file() and p.suffix != ".png"}
    assert files == {p.relative_to(inline) for p in inline.rglob("*") if p.is_file()}


def test_cell_figures_change_no_result(studies) -> None:
    """The figures a simulated subject never opens are drawn only when asked for (the pool's
    study asked), and drawing them changes no number (the results are the inline ones)."""
    inline, drawn = studies["inline"], studies["pool"]
    results = _results(drawn)
    for name, expected in _results(inline).items():
        expected = json.loads(json.dumps(expected).replace(str(inline), str(drawn)))
        _assert_close(results[name], expected, name)
    assert not list(inline.rglob("*.png")) and not list(studies["ray"].rglob("*.png"))
    pngs = {p.name for p in drawn.rglob("*.png")}
    assert {"loss.png", "paths.png"} <= pngs
    assert any(name.endswith("-visual_demo000.png") for name in pngs), pngs


def test_a_finished_study_on_the_cluster_runs_nothing_again(cluster, studies) -> None:
    ran = run_stages(CONFIG, studies["ray"], executor="ray", ray_address=cluster.address,
                     progress=False)  # fmt: skip
    assert ran == {"dynamics": 0, "sessions": 0, "policies": 0, "evaluations": 0}


def test_a_detached_cell_writes_what_it_writes_in_place(studies, tmp_path) -> None:
    """A worker without the driver's folder, given the files of :func:`cell_inputs`, returns
    the files the same cell wrote in the study folder, and writes nothing there."""
    inline = studies["inline"]
    cell = Cell("sessions", "peg", 0, "none")
    before = sorted(inline.rglob("*"))
    files = run_cell_detached(cell, CONFIG, pack(inline, cell_inputs(cell, CONFIG, inline)))
    assert sorted(inline.rglob("*")) == before
    unpack(files, tmp_path)
    for name in files:
        if name == cell.result_path(Path()).as_posix():
            continue  # its elapsed_s differs
        got, expected = (tmp_path / name).read_bytes(), (inline / name).read_bytes()
        if name.endswith(".json"):  # they name the study folder they were unpacked into
            got = got.replace(str(tmp_path).encode(), str(inline).encode())
        assert got == expected, name
    assert cell.result_path(Path()).as_posix() in files


def _kill_the_first_cell_worker(stop: threading.Event) -> list[int]:
    """Wait for a Ray worker process running a cell, SIGKILL it once; its pid."""
    while not stop.is_set():
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                title = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if title.startswith(b"ray::run_cell_detached"):
                os.kill(int(pid), signal.SIGKILL)
                return [int(pid)]
        time.sleep(0.05)
    return []


EVALUATION = Cell("evaluations", "peg", 0, "visual", "bco")
"""A short cell (one rollout) that the kill tests run again."""


def _run_while_killing(cluster, studies, root: Path, retries: int) -> tuple[list[int], Any]:
    """A copy of the finished study less :data:`EVALUATION`'s result, run on the cluster
    while a worker running the cell is killed; the killed pid and what the study gave."""
    shutil.copytree(studies["inline"], root)
    EVALUATION.result_path(root).unlink()
    stop, outcome = threading.Event(), {}

    def study() -> None:
        try:
            outcome["ran"] = run_stages(
                CONFIG, root, executor="ray", ray_address=cluster.address,
                stages=("evaluations",), retries=retries, progress=False,
            )  # fmt: skip
        except Exception as err:  # the test looks at what the study raised
            outcome["error"] = err
        finally:
            stop.set()

    thread = threading.Thread(target=study)
    thread.start()
    killed = _kill_the_first_cell_worker(stop)
    thread.join()
    return killed, outcome


def test_a_cell_whose_worker_dies_is_run_again(cluster, studies, tmp_path) -> None:
    root = tmp_path / "study"
    killed, outcome = _run_while_killing(cluster, studies, root, retries=1)
    assert killed, "no cell ran in a Ray worker"
    assert outcome == {"ran": {"evaluations": 1}}
    assert EVALUATION.result_path(root).is_file()


def test_a_cell_whose_worker_dies_past_its_retries_is_named(cluster, studies, tmp_path) -> None:
    root = tmp_path / "study"
    killed, outcome = _run_while_killing(cluster, studies, root, retries=0)
    assert killed, "no cell ran in a Ray worker"
    assert isinstance(outcome.get("error"), CellFailedError)
    assert f"cell evaluations/peg/{EVALUATION.name} failed on Ray" in str(outcome["error"])
    assert not EVALUATION.result_path(root).exists()


def test_a_cell_that_raises_is_named_with_every_executor(tmp_path) -> None:
    """A policy cell run before its session exists fails, on a local Ray too."""
    for executor in ("process", "ray"):
        with pytest.raises(CellFailedError, match=r"cell policies/peg/subject00-\S+ failed"):
            run_stages(CONFIG, tmp_path / executor, executor=executor, stages=("policies",),
                       progress=False)  # fmt: skip
