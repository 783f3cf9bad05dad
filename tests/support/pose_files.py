"""Pose recordings on disk in the formats the file pose sources read."""

from __future__ import annotations

from pathlib import Path

import numpy as np

HEADER = "t,x,y,z,roll,pitch,yaw"


def write_csv(path: Path, t: np.ndarray, poses: np.ndarray) -> Path:
    rows = [",".join(repr(float(v)) for v in [ti, *p]) for ti, p in zip(t, poses, strict=True)]
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    return path


def write_npz(path: Path, t: np.ndarray, poses: np.ndarray) -> Path:
    names = ["x", "y", "z", "roll", "pitch", "yaw"]
    np.savez(path, t=t, **{n: poses[:, i] for i, n in enumerate(names)})
    return path
