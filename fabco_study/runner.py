"""Runs a study's unfinished cells, stage after stage: inline, in a process pool, or on Ray.

- ``process``: one worker runs the cells inline; more run them in a
  ``concurrent.futures.ProcessPoolExecutor`` (spawned processes sharing the cores, each with
  ``cores // workers`` torch threads). Cells read and write the study folder directly.
- ``ray``: every cell is a Ray task. Without an address a local Ray instance with
  ``workers`` CPUs is started; with one (``ray_address``, else ``RAY_ADDRESS``, as Ray reads
  it; ``auto`` for the cluster running on this machine) the runner connects to that
  cluster, whose CPUs then decide how many cells run at once.
  A cell gets the files it reads as task arguments and runs in a temporary study folder on
  its node; the files it writes come back to the driver, which writes them into the study
  folder (:mod:`fabco_study.cell_files`), so the nodes need no shared filesystem, only the
  toolkit installed (the same environment as the driver). A task whose worker process or
  node dies is run again up to ``retries`` times; a cell that still fails, or that raises,
  stops the study with an error that names the cell.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from fabco_study.cell_files import cell_inputs, pack, run_cell_detached, unpack
from fabco_study.cells import STAGES, Cell, check_study_folder, run_cell, study_cells
from fabco_study.config import StudyConfig

EXECUTORS = ("process", "ray")
RAY_RETRIES = 2
"""Default times a Ray task is run again after its worker process or node died."""


class CellFailedError(RuntimeError):
    """A study cell failed (raised, or its Ray worker died more often than it is retried)."""


def _init_worker(threads: int) -> None:
    """Share the cores between workers: one process, ``threads`` torch threads."""
    import torch

    torch.set_num_threads(threads)


def _cell_id(cell: Cell) -> str:
    return f"{cell.stage}/{cell.task}/{cell.name}"


class _Runner:
    """Runs a stage's cells inline (one worker), in one process pool or as Ray tasks, and
    ticks ``bar`` per finished cell; the pool (or the Ray connection) is made once for all
    stages."""

    def __init__(
        self, executor: str, workers: int, bar: tqdm, ray_address: str | None, retries: int
    ) -> None:
        self.executor, self.workers, self.bar = executor, workers, bar
        self.pool: ProcessPoolExecutor | None = None
        self.started_ray = False
        if executor == "ray":
            try:
                import ray
            except ImportError as err:
                raise RuntimeError(
                    "--executor ray needs Ray: install the 'ray' extra "
                    "(pip install 'fabco[ray]', or uv sync --extra ray)"
                ) from err
            if not ray.is_initialized():
                address = ray_address or os.environ.get("RAY_ADDRESS")
                options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
                if address:
                    ray.init(address=address, **options)
                else:
                    # "local": a new instance even where a cluster runs on this machine.
                    ray.init(address="local", num_cpus=workers, **options)
                self.started_ray = True
            self.ray = ray
            self.remote = ray.remote(num_cpus=1, max_retries=retries)(run_cell_detached)

    def run(self, cells: list[Cell], config: StudyConfig, root: Path) -> None:
        if self.executor == "ray":
            self._run_on_ray(cells, config, root)
        elif self.workers == 1:
            for cell in cells:
                try:
                    run_cell(cell, config, root)
                except Exception as err:
                    raise CellFailedError(f"cell {_cell_id(cell)} failed: {err}") from err
                self.bar.update()
        else:
            if self.pool is None:
                threads = max(1, (os.cpu_count() or 1) // self.workers)
                self.pool = ProcessPoolExecutor(
                    self.workers,
                    mp_context=get_context("spawn"),
                    initializer=_init_worker,
                    initargs=(threads,),
                )
            pending = {self.pool.submit(run_cell, cell, config, root): cell for cell in cells}
            while pending:
                done, _ = wait(pending, return_when=FIRST_EXCEPTION)
                for future in done:
                    cell = pending.pop(future)
                    if (error := future.exception()) is not None:
                        raise CellFailedError(f"cell {_cell_id(cell)} failed: {error}") from error
                    self.bar.update()

    def _run_on_ray(self, cells: list[Cell], config: StudyConfig, root: Path) -> None:
        # Each input is put in Ray's object store once (the models go to every session).
        stored: dict[Path, Any] = {}

        def stored_files(path: Path) -> Any:
            if path not in stored:
                stored[path] = self.ray.put(pack(root, [path]))
            return stored[path]

        pending = {}
        for cell in cells:
            inputs = [stored_files(path) for path in cell_inputs(cell, config, root)]
            pending[self.remote.remote(cell, config, *inputs)] = cell
        while pending:
            done, _ = self.ray.wait(list(pending), num_returns=1)
            cell = pending.pop(done[0])
            try:
                files = self.ray.get(done[0])
            except self.ray.exceptions.RayError as err:
                for ref in pending:
                    self.ray.cancel(ref)
                raise CellFailedError(f"cell {_cell_id(cell)} failed on Ray: {err}") from err
            unpack(files, root)
            self.bar.update()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
        if self.started_ray:
            self.ray.shutdown()


def run_stages(
    config: StudyConfig,
    root: str | Path,
    *,
    workers: int = 1,
    executor: str = "process",
    progress: bool = True,
    stages: Iterable[str] = STAGES,
    ray_address: str | None = None,
    retries: int = RAY_RETRIES,
    stage_times: dict[str, float] | None = None,
) -> dict[str, int]:
    """Run every unfinished cell of ``config`` in ``root``, stage after stage.

    Args:
        workers: parallel cells (processes, or the CPUs of a local Ray instance).
        executor: ``process`` (``concurrent.futures.ProcessPoolExecutor``) or ``ray``.
        progress: a tqdm bar over all cells (finished ones counted from the start).
        stages: the stages to run (each needs the earlier ones finished).
        ray_address: the Ray cluster to connect to (``ray``; default ``RAY_ADDRESS``, else
            a local instance).
        retries: times a Ray task is run again after its worker process or node died.
        stage_times: filled with each stage's wall time (s), where given.

    Returns:
        cells run now, per stage.

    Raises:
        CellFailedError: a cell failed; the message names it. The cells finished before it
            keep their results, so a second run resumes there.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    if ray_address is not None and executor != "ray":
        raise ValueError("ray_address needs executor='ray'")
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    check_study_folder(config, root)
    cells = study_cells(config)
    total = sum(len(c) for c in cells.values())
    finished = sum(c.result_path(root).is_file() for stage in cells.values() for c in stage)
    ran: dict[str, int] = {}
    with tqdm(total=total, initial=finished, unit="cell", disable=not progress) as bar:
        runner = _Runner(executor, workers, bar, ray_address, retries)
        try:
            for stage in stages:
                start = time.perf_counter()
                todo = [c for c in cells[stage] if not c.result_path(root).is_file()]
                bar.set_description(stage)
                # A within design's later session needs the subject's earlier ones.
                for period in sorted({c.period for c in todo}):
                    runner.run([c for c in todo if c.period == period], config, root)
                ran[stage] = len(todo)
                if stage_times is not None:
                    stage_times[stage] = time.perf_counter() - start
        finally:
            runner.close()
    return ran
