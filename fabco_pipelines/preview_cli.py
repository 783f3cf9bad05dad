"""``fabco-preview``: roll the robot along a feasible scripted path in both tasks.

Prints what happened in each task and writes a rendered PNG of the final frame
(:func:`fabco_envs.preview.preview`), so a new user can see the envs work. Renders headless
with ``MUJOCO_GL=egl`` unless ``MUJOCO_GL`` says otherwise. Exit status 0 / 1 (a failure,
one line on stderr) / 2 (a usage error).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

from fabco_envs import TASKS
from fabco_envs.preview import preview
from fabco_pipelines.cli_support import run_cli


def build_parser() -> argparse.ArgumentParser:
    """The ``fabco-preview`` argument parser."""
    parser = argparse.ArgumentParser(prog="fabco-preview", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--output-dir",
        type=Path,
        default=Path("outputs/preview"),
        help="where the PNGs go (default: %(default)s)",
    )
    parser.add_argument("--seed", type=int, default=0, help="reset seed (default: %(default)s)")
    return parser


def _preview(args: argparse.Namespace) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    args.output_dir.mkdir(parents=True, exist_ok=True)
    for env_id in TASKS:
        result = preview(env_id, args.output_dir, args.seed)
        flags = {k: v for k, v in result.items() if k not in ("steps", "seconds", "image")}
        print(f"{env_id}: {result['steps']} steps ({result['seconds']:.2f} s) {flags}")
        print(f"  rendered: {result['image']}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fabco-preview``; returns the exit status."""
    return run_cli(build_parser(), _preview, argv)


if __name__ == "__main__":
    raise SystemExit(main())
