"""Keep a scored dataset's feasible episodes, with LeRobot's own ``delete_episodes``.

:func:`filter_episodes` drops every episode whose mean f_t is below ``min_mean_f``, or whose
share of weight-0 steps is above ``max_weight_zero_share`` (either rule or both), writes the
rest to a new dataset with ``lerobot.datasets.dataset_tools.delete_episodes`` (which
re-indexes the kept episodes 0 … n-1 in their order), and gives the new dataset the source's
sidecar with the kept episodes' entries under their new indices and ``filtered_from`` (the
source, the rule and the kept episodes' old indices). The source is never modified.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_tools import delete_episodes

from fabco_datasets.episodes import read_sidecar
from fabco_datasets.quality_report import EpisodeQuality, episode_quality
from fabco_datasets.schema import SIDECAR_PATH
from fabco_datasets.validation import check_valid_dataset


@dataclass(frozen=True)
class FilterResult:
    """The new dataset's ``root``, the episodes kept (source indices, in order) and those
    dropped, each with why."""

    root: Path
    kept: list[int]
    dropped: dict[int, str]


def filter_episodes(
    root: str | Path,
    output_root: str | Path,
    *,
    min_mean_f: float | None = None,
    max_weight_zero_share: float | None = None,
    repo_id: str | None = None,
) -> FilterResult:
    """Write the episodes of the scored dataset at ``root`` that pass the rule to
    ``output_root`` (must not exist). ``min_mean_f`` and ``max_weight_zero_share`` are in
    [0, 1]; at least one is given. Raises ``ValueError`` before anything is written for a
    bad rule, an existing output root, an invalid source, or a rule that drops every
    episode."""
    root, output_root = Path(root), Path(output_root)
    if min_mean_f is None and max_weight_zero_share is None:
        raise ValueError("give a rule: --min-mean-f and/or --max-weight-zero-share")
    rule = {"min_mean_f": min_mean_f, "max_weight_zero_share": max_weight_zero_share}
    for name, value in rule.items():
        if value is not None and not 0.0 <= value <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    if output_root.exists():
        raise ValueError(f"--output-root {output_root} exists; the filtered copy needs a new one")
    check_valid_dataset(root)
    dropped = {
        q.episode: why
        for q in episode_quality(root)
        if (why := _why_dropped(q, min_mean_f, max_weight_zero_share))
    }
    sidecar = read_sidecar(root)
    total = len(sidecar["episodes"])
    kept = [i for i in range(total) if i not in dropped]
    if not kept:
        raise ValueError(f"the rule drops every one of the {total} episodes of {root}")
    sidecar["episodes"] = {str(new): sidecar["episodes"][str(old)] for new, old in enumerate(kept)}
    sidecar["filtered_from"] = {"root": str(root), "rule": rule, "episodes": kept}
    output_root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=output_root.parent, prefix=f".{output_root.name}.filtering-"))
    try:
        # Nothing is decoded here; naming pyav spares lerobot's probe of torchcodec.
        source = LeRobotDataset(root.name, root=root, video_backend="pyav")
        name = repo_id or output_root.name
        if dropped:
            delete_episodes(source, sorted(dropped), output_dir=tmp / "dataset", repo_id=name)
        else:  # nothing to drop: LeRobot's tool refuses an empty list; the copy is the source
            shutil.copytree(root, tmp / "dataset")
        (tmp / "dataset" / SIDECAR_PATH).write_text(json.dumps(sidecar, indent=2))
        os.replace(tmp / "dataset", output_root)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return FilterResult(output_root, kept, dropped)


def _why_dropped(
    q: EpisodeQuality, min_mean_f: float | None, max_weight_zero_share: float | None
) -> str | None:
    """Why the rule drops episode ``q`` (None: kept)."""
    reasons = []
    if min_mean_f is not None and q.mean_f < min_mean_f:
        reasons.append(f"mean f_t {q.mean_f:.3f} < {min_mean_f:g}")
    if max_weight_zero_share is not None and q.weight_zero_share > max_weight_zero_share:
        reasons.append(f"weight-0 share {q.weight_zero_share:.0%} > {max_weight_zero_share:.0%}")
    return "; ".join(reasons) or None
