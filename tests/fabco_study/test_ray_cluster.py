"""The study on a real local Ray cluster of two nodes: connecting by address, cells that carry
their files (no shared folder assumed), results equal to the process executor's, and a cell
whose worker dies retried or reported by name."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from fabco_study.cell_files import STUDY_MARKER, cell_inputs, pack, run_cell_detached
from fabco_study.cells import Cell
from fabco_study.config import StudyConfig
from fabco_study.runner import CellFailedError, run_stages

ray = pytest.importorskip("ray", reason="the ray extra is not installed")
cluster_utils = pytest.importorskip("ray.cluster_utils")

pytestmark = pytest.mark.slow

CONFIG = StudyConfig(
    tasks=("peg",),
    subjects=1,
    demonstrations={"peg": 2},
    rollouts={"peg": 1},
    dynamics_episodes=12,
    dynamics_epochs=2,
    policy_epochs=2,
)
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


def test_a_study_on_a_two_node_cluster_equals_the_process_executors(cluster, tmp_path) -> None:
    on_ray, local = tmp_path / "ray", tmp_path / "process"
    ran = run_stages(CONFIG, on_ray, executor="ray", ray_address=cluster.address, progress=False)
    assert ran == {"dynamics": 1, "sessions": 2, "policies": 5, "evaluations": 5}
    run_stages(CONFIG, local, workers=2, progress=False)
    ray_results, local_results = _results(on_ray), _results(local)
    assert ray_results.keys() == local_results.keys()
    for name in local_results:
        # Paths in the results name the driver's folder, not a worker's temporary one.
        text = json.dumps(ray_results[name])
        assert STUDY_MARKER not in text and "fabco-cell-" not in text, name
        local_text = json.dumps(local_results[name]).replace(str(local), str(on_ray))
        _assert_close(ray_results[name], json.loads(local_text), name)
    files = {p.relative_to(on_ray) for p in on_ray.rglob("*") if p.is_file()}
    assert files == {p.relative_to(local) for p in local.rglob("*") if p.is_file()}
    assert run_stages(CONFIG, on_ray, executor="ray", ray_address=cluster.address,
                      progress=False) == dict.fromkeys(ran, 0)  # fmt: skip


def test_the_address_can_come_from_ray_address(cluster, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("RAY_ADDRESS", cluster.address)
    ran = run_stages(CONFIG, tmp_path, executor="ray", stages=("dynamics",), progress=False)
    assert ran == {"dynamics": 1}
    assert Cell("dynamics", "peg").result_path(tmp_path).is_file()


def test_a_detached_cell_needs_only_the_files_it_is_given(tmp_path) -> None:
    """What a worker without the driver's folder gets: the files of :func:`cell_inputs`."""
    run_stages(CONFIG, tmp_path, stages=("dynamics",), progress=False)
    cell = Cell("sessions", "peg", 0, "none")
    files = run_cell_detached(cell, CONFIG, pack(tmp_path, cell_inputs(cell, CONFIG, tmp_path)))
    assert cell.result_path(Path()).as_posix() in files
    assert not cell.result_path(tmp_path).exists()  # nothing was written in the driver's folder
    assert any(name.startswith(cell.folder(Path()).as_posix()) for name in files)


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


def _run_while_killing(cluster, root: Path, retries: int) -> tuple[list[int], Any]:
    stop, outcome = threading.Event(), {}

    def study() -> None:
        try:
            outcome["ran"] = run_stages(
                CONFIG, root, executor="ray", ray_address=cluster.address,
                stages=("dynamics",), retries=retries, progress=False,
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


def test_a_cell_whose_worker_dies_is_run_again(cluster, tmp_path) -> None:
    killed, outcome = _run_while_killing(cluster, tmp_path, retries=1)
    assert killed, "no cell ran in a Ray worker"
    assert outcome == {"ran": {"dynamics": 1}}
    assert Cell("dynamics", "peg").result_path(tmp_path).is_file()


def test_a_cell_whose_worker_dies_past_its_retries_is_named(cluster, tmp_path) -> None:
    killed, outcome = _run_while_killing(cluster, tmp_path, retries=0)
    assert killed, "no cell ran in a Ray worker"
    assert isinstance(outcome.get("error"), CellFailedError)
    assert "cell dynamics/peg/dynamics failed on Ray" in str(outcome["error"])
    assert not Cell("dynamics", "peg").result_path(tmp_path).exists()


def test_a_cell_that_raises_is_named_with_every_executor(tmp_path) -> None:
    """A policy cell run before its session exists fails, on a local Ray too."""
    for executor in ("process", "ray"):
        with pytest.raises(CellFailedError, match=r"cell policies/peg/subject00-\S+ failed"):
            run_stages(CONFIG, tmp_path / executor, executor=executor, stages=("policies",),
                       progress=False)  # fmt: skip
