"""Where a study population's time goes: a sampling profile of its cells, per stage and hot
function.

Runs a slice of one full-budget population (``--tasks``; the dynamics cells, then every
cell of the subjects ``--subjects``, stage after stage) inline in one process with one torch
thread and one BLAS thread, as a pool worker runs them, under the sampling profiler
``py-spy`` (a development tool, not a dependency: ``uv pip install py-spy``). From its
samples it records per stage the seconds sampled and, per function (``name (file)``), the
share of the stage's samples in which the function is on the stack (inclusive) and at the
top of it (self); the inclusive list holds the toolkit's own functions (``fabco_*``
packages), where a stage's time is spent in the pipeline, and the self list any function,
where the processor spends it. Printed and written as JSON (``--output``).

    python benchmarks/study_profile.py --tasks peg,circle --subjects 0,1 \\
        --output results/study_profile_v0.json
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

from fabco_pipelines.provenance import write_results
from fabco_study.cells import STAGES, check_study_folder, run_cell, study_cells
from fabco_study.config import TASKS, StudyConfig

RATE = 50
"""Samples per second."""
STAGE_FRAMES = {"_dynamics": "dynamics", "_session": "sessions", "_policy": "policies",
                "_evaluation": "evaluations"}  # fmt: skip
"""The cell function on a sample's stack -> its stage."""
TOP = 15
"""Functions kept per stage and kind (inclusive, self)."""
_LINE = re.compile(r":\d+\)$")
_OWN = re.compile(r"\(fabco_\w+/")
"""A frame of the toolkit's own packages (``name (fabco_x/module.py)``)."""


def run_slice(config: StudyConfig, root: Path, subjects: set[int]) -> dict[str, float]:
    """Run the dynamics cells and the cells of ``subjects`` in ``root``; seconds per stage."""
    import torch

    torch.set_num_threads(1)  # as in a pool of workers sharing the cores
    root.mkdir(parents=True, exist_ok=True)
    check_study_folder(config, root)
    seconds: dict[str, float] = defaultdict(float)
    for stage, cells in study_cells(config).items():
        for cell in cells:
            if stage != "dynamics" and cell.subject not in subjects:
                continue
            start = time.perf_counter()
            run_cell(cell, config, root)
            seconds[stage] += time.perf_counter() - start
            print(f"{stage}/{cell.task}/{cell.name}: {time.perf_counter() - start:.1f} s",
                  flush=True)  # fmt: skip
    return dict(seconds)


def summarise(raw: Path, rate: int = RATE, top: int = TOP) -> dict[str, dict]:
    """Per stage, from py-spy's raw (collapsed-stack) output: seconds sampled and the top
    functions by inclusive and by self share (fractions of the stage's samples)."""
    samples: Counter[str] = Counter()
    inclusive: dict[str, Counter[str]] = defaultdict(Counter)
    own: dict[str, Counter[str]] = defaultdict(Counter)
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack:
            continue
        frames = [_LINE.sub(")", f.strip()) for f in stack.split(";")]
        stage = next(
            (STAGE_FRAMES[f.split(" ")[0]] for f in frames
             if f.split(" ")[0] in STAGE_FRAMES and "fabco_study/cells.py" in f),
            None,
        )  # fmt: skip
        if stage is None:
            continue
        n = int(count)
        samples[stage] += n
        inclusive[stage].update({f: n for f in set(frames)})
        own[stage][frames[-1]] += n
    result = {}
    for stage in STAGES:
        if not samples[stage]:
            continue
        total = samples[stage]
        # Frames on every sample of the stage (the script, run_cell, the cell function) say
        # nothing about where its time goes.
        spread = [
            (f, n / total)
            for f, n in inclusive[stage].most_common()
            if n < total and _OWN.search(f)
        ]
        result[stage] = {
            "sampled_s": total / rate,
            "inclusive": dict(spread[:top]),
            "self": {f: n / total for f, n in own[stage].most_common(top)},
        }
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="peg,circle", help=f"comma list of {', '.join(TASKS)}")
    parser.add_argument("--subjects", default="0,1", help="comma list of subjects profiled")
    parser.add_argument("--output", type=Path, help="JSON file to write")
    parser.add_argument("--slice", type=Path, help=argparse.SUPPRESS)  # the profiled child
    args = parser.parse_args(argv)
    tasks = tuple(t for t in args.tasks.split(",") if t)
    try:
        subjects = {int(s) for s in args.subjects.split(",") if s.strip()}
        config = StudyConfig.full(tasks=tasks)
    except ValueError as err:
        parser.error(str(err))
    if not subjects or not subjects <= set(range(config.subjects)):
        parser.error(f"--subjects must name subjects in 0..{config.subjects - 1}")
    if args.slice is not None:
        seconds = run_slice(config, args.slice, subjects)
        (args.slice / "stage_seconds.json").write_text(json.dumps(seconds))
        return
    if args.output is not None and args.output.is_dir():
        parser.error(f"--output {args.output} is a folder, not a file")
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(spy).is_file():
        parser.error("py-spy is not installed: uv pip install py-spy (a development tool)")
    with tempfile.TemporaryDirectory(prefix="fabco-profile-") as tmp:
        raw, root = Path(tmp) / "samples.txt", Path(tmp) / "study"
        child = [sys.executable, __file__, "--tasks", args.tasks, "--subjects", args.subjects,
                 "--slice", str(root)]  # fmt: skip
        subprocess.run(
            [spy, "record", "--rate", str(RATE), "--format", "raw", "-o", str(raw), "--", *child],
            check=True,
        )
        stages = summarise(raw)
        seconds = json.loads((root / "stage_seconds.json").read_text())
    for stage, entry in stages.items():
        print(f"\n{stage}: {seconds[stage]:.1f} s wall, {entry['sampled_s']:.1f} s sampled")
        for name, share in list(entry["inclusive"].items())[:8]:
            print(f"  {share:6.1%}  {name}")
    if args.output is not None:
        result = {
            "tasks": list(tasks),
            "subjects": sorted(subjects),
            "rate_hz": RATE,
            "stage_wall_s": seconds,
            "stages": stages,
        }
        write_results(args.output, result, "benchmarks/study_profile.py", argv)


if __name__ == "__main__":
    main()
