"""A quality report of a scored dataset: which episodes to look at first, and why.

For a dataset with FABCO's scores (a recorded session, or a dataset made elsewhere and
scored by ``fabco-dataset score``), :func:`episode_quality` measures each episode: its
length, the share of its steps with f_t < κ (the steps FPL's step weight rejects, before the
γ run rule), its mean f_t, its share of weight-0 steps, the pose component that is least
feasible where it is infeasible, and how far its motion goes past the robot's limits there:
the peak linear and angular speed of the scored tool pose against the robot's caps
(``|Δp| fps`` over ``max_linear_speed``, m/s; the same for rad/s), and the largest distance
past the task's workspace (m, :func:`fabco_envs.workspace.workspace_excess`) with its side.

:func:`write_quality_report` ranks the episodes by their infeasible share (then by mean
f_t), draws each flagged episode's feedback figure (the path coloured by f_t, f_{t,d} per
component over time) and writes ``report.md`` beside the PNGs: a summary, the ranking, one
section per flagged episode. Length is controlled for: the report gives Spearman's rank
correlation between the infeasible share and the episode length, and says the score mostly
tracks length when ``|rho| >= LENGTH_RHO`` with ``p < 0.05``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from fabco_datasets.episodes import load_episodes, read_info, read_sidecar
from fabco_datasets.feedback_figure import plot_feedback
from fabco_datasets.schema import POSE_NAMES, SCORE_COLUMNS, TOOL_POSE
from fabco_envs.robot import RobotLimits, wrap_angle
from fabco_envs.tasks import task_spec
from fabco_envs.workspace import workspace_excess

LENGTH_RHO = 0.5
"""|Spearman's rho| between infeasible share and episode length from which the report says
the score mostly tracks length (with p < 0.05). Fixed before any report was read."""
SIDES = ("-x", "-y", "", "+x", "+y", "+z")
"""Workspace sides in the order of :func:`_excess_side`'s columns (the floor is no bound)."""


@dataclass(frozen=True)
class EpisodeQuality:
    """One episode's scores and how far it goes past the robot's limits (see the module
    docstring); speeds in m/s and rad/s, distances in m, times in s."""

    episode: int
    length: int
    duration_s: float
    infeasible_share: float
    mean_f: float
    weight_zero_share: float
    worst_component: str | None
    """The pose component with the lowest mean f_{t,d} over the infeasible steps (None if
    there are none)."""
    first_infeasible_s: float | None
    peak_speed: float
    speed_limit: float
    peak_angular_speed: float
    angular_speed_limit: float
    workspace_excess: float
    workspace_side: str | None

    @property
    def flagged(self) -> bool:
        """Whether any step is infeasible (f_t < κ)."""
        return self.infeasible_share > 0

    def sentence(self) -> str:
        """Where, which component, how far past which limit, in words."""
        if not self.flagged:
            return f"episode {self.episode}: every step feasible (f_t >= κ)"
        parts = [
            f"episode {self.episode}: {self.infeasible_share:.0%} of its {self.length} steps "
            f"infeasible, the first at {self.first_infeasible_s:.2f} s; least feasible "
            f"component {self.worst_component}"
        ]
        if self.peak_speed > self.speed_limit:
            parts.append(
                f"peak speed {self.peak_speed:.3f} m/s, {self.peak_speed / self.speed_limit:.1f}x "
                f"the robot's {self.speed_limit:g} m/s"
            )
        if self.peak_angular_speed > self.angular_speed_limit:
            parts.append(
                f"peak turn rate {self.peak_angular_speed:.2f} rad/s, "
                f"{self.peak_angular_speed / self.angular_speed_limit:.1f}x the robot's "
                f"{self.angular_speed_limit:g} rad/s"
            )
        if self.workspace_excess > 0:
            parts.append(
                f"{self.workspace_excess * 1000:.1f} mm past the workspace's "
                f"{self.workspace_side} side"
            )
        return "; ".join(parts)


def _pose_key(root: str | Path) -> str:
    """The scored tool pose: ``fabco.tool_pose`` of a scored dataset, a session's state."""
    return TOOL_POSE if TOOL_POSE in read_info(root)["features"] else "observation.state"


def _scored_episodes(root: str | Path) -> tuple[dict, str, list[dict[str, np.ndarray]]]:
    """The sidecar, the scored pose's feature and the episodes of the dataset at ``root``."""
    key = _pose_key(root)
    return read_sidecar(root), key, load_episodes(root, required=(key, *SCORE_COLUMNS))


def episode_quality(root: str | Path) -> list[EpisodeQuality]:
    """:class:`EpisodeQuality` of every episode of the scored dataset at ``root``, in order."""
    return _qualities(*_scored_episodes(root))


def _qualities(
    sidecar: dict, key: str, episodes: list[dict[str, np.ndarray]]
) -> list[EpisodeQuality]:
    limits = RobotLimits.from_dict(sidecar["robot_limits"])
    low, high = (np.asarray(v, dtype=float) for v in task_spec(sidecar["task"]).workspace)
    fps = float(sidecar["fps"])
    qualities = []
    for e in episodes:
        index = e["episode_index"]
        entry = sidecar["episodes"][str(index)]
        poses = e[key].astype(np.float64)
        f_t, f_td = e["feasibility"].astype(np.float64), e["feasibility.pose"]
        infeasible = f_t < entry["kappa"]
        step = np.diff(poses, axis=0)
        step[:, 3:] = wrap_angle(step[:, 3:])
        speed = np.linalg.norm(step[:, :3], axis=1) * fps
        turn = np.linalg.norm(step[:, 3:], axis=1) * fps
        excess = workspace_excess(poses[:, :3], low, high)
        worst = first_at = None
        if infeasible.any():
            worst = POSE_NAMES[int(np.argmin(f_td[infeasible].mean(axis=0)))]
            first_at = float(np.flatnonzero(infeasible)[0] / fps)
        distance, side = _excess_side(poses[:, :3], low, high, excess)
        qualities.append(
            EpisodeQuality(
                episode=index,
                length=len(f_t),
                duration_s=len(f_t) / fps,
                infeasible_share=float(infeasible.mean()),
                mean_f=float(f_t.mean()),
                weight_zero_share=float(np.mean(e["weight"] == 0)),
                worst_component=worst,
                first_infeasible_s=first_at,
                peak_speed=float(speed.max(initial=0.0)),
                speed_limit=limits.max_linear_speed,
                peak_angular_speed=float(turn.max(initial=0.0)),
                angular_speed_limit=limits.max_angular_speed,
                workspace_excess=distance,
                workspace_side=side,
            )
        )
    return qualities


def _excess_side(
    positions: np.ndarray, low: np.ndarray, high: np.ndarray, excess: np.ndarray
) -> tuple[float, str | None]:
    """The largest distance (m) past the workspace and the side it is past (None inside)."""
    if not excess.max(initial=0.0) > 0:
        return 0.0, None
    row, axis = np.unravel_index(int(np.argmax(excess)), excess.shape)
    above = positions[row, axis] > high[axis]
    return float(excess[row, axis]), SIDES[axis + 3 if above else axis]


def ranked(qualities: list[EpisodeQuality]) -> list[EpisodeQuality]:
    """Episodes by infeasible share (highest first), then by mean f_t (lowest first)."""
    return sorted(qualities, key=lambda q: (-q.infeasible_share, q.mean_f, q.episode))


@dataclass(frozen=True)
class LengthControl:
    """Spearman's rank correlation between the infeasible share and the episode length."""

    rho: float | None
    p: float | None

    @property
    def tracks_length(self) -> bool:
        """Whether the score mostly tracks length (``|rho| >= LENGTH_RHO``, ``p < 0.05``)."""
        return self.rho is not None and abs(self.rho) >= LENGTH_RHO and self.p < 0.05

    def sentence(self) -> str:
        if self.rho is None:
            return "too few episodes, or no spread in length or score, to relate them"
        verdict = (
            "the infeasible share mostly tracks episode length: longer episodes are not "
            "worse demonstrations for being long, look at where their steps fail"
            if self.tracks_length
            else "the infeasible share does not mostly track episode length"
        )
        return f"Spearman's rho {self.rho:+.2f} (p = {self.p:.2g}) with length: {verdict}"


def length_control(qualities: list[EpisodeQuality]) -> LengthControl:
    """:class:`LengthControl` of ``qualities`` (None where it is undefined: fewer than 3
    episodes, or one of the two constant)."""
    shares = [q.infeasible_share for q in qualities]
    lengths = [q.length for q in qualities]
    if len(qualities) < 3 or len(set(shares)) < 2 or len(set(lengths)) < 2:
        return LengthControl(None, None)
    result = spearmanr(shares, lengths)
    return LengthControl(float(result.statistic), float(result.pvalue))


@dataclass(frozen=True)
class QualityReport:
    """What :func:`write_quality_report` wrote (``path`` of ``report.md``) and found."""

    path: Path
    qualities: list[EpisodeQuality]
    length: LengthControl


def write_quality_report(root: str | Path, output_dir: str | Path, top: int = 10) -> QualityReport:
    """Write ``report.md`` and one PNG per flagged episode (at most ``top``, the worst first)
    into ``output_dir`` for the scored dataset at ``root``."""
    root, output_dir = Path(root), Path(output_dir)
    sidecar, key, loaded = _scored_episodes(root)
    spec = task_spec(sidecar["task"])
    qualities = _qualities(sidecar, key, loaded)
    order = ranked(qualities)
    flagged = [q for q in order if q.flagged][:top]
    control = length_control(qualities)
    output_dir.mkdir(parents=True, exist_ok=True)
    episodes = {e["episode_index"]: e for e in loaded}
    figures = {}
    for q in flagged:
        e = episodes[q.episode]
        figures[q.episode] = plot_feedback(
            e[key].astype(np.float64),
            e["feasibility"],
            e["feasibility.pose"],
            output_dir / f"episode_{q.episode:04d}.png",
            workspace=spec.workspace,
            title=f"{root.name}: episode {q.episode}",
            fps=round(float(sidecar["fps"])),
            kappa=sidecar["episodes"][str(q.episode)]["kappa"],
        ).name
    total = sum(q.length for q in qualities)
    lines = [
        f"# Feasibility report: {root.name}",
        "",
        f"Scored for `{spec.env_id}` (robot limits {qualities[0].speed_limit:g} m/s, "
        f"{qualities[0].angular_speed_limit:g} rad/s) at {sidecar['fps']} Hz."
        if qualities
        else f"Scored for `{spec.env_id}`; no episodes.",
        "",
        "| episodes | steps | mean f_t | steps infeasible (f_t < κ) | weight-0 steps | "
        "episodes flagged |",
        "|---|---|---|---|---|---|",
        f"| {len(qualities)} | {total} | {_mean(qualities, 'mean_f', total):.3f} | "
        f"{_mean(qualities, 'infeasible_share', total):.1%} | "
        f"{_mean(qualities, 'weight_zero_share', total):.1%} | "
        f"{sum(q.flagged for q in qualities)} |",
        "",
        f"Length: {control.sentence()}.",
        "",
        "## Episodes, the least feasible first",
        "",
        "| rank | episode | length (s) | infeasible | mean f_t | weight 0 | least feasible "
        "| peak speed / limit | past the workspace (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rank, q in enumerate(order, start=1):
        lines.append(
            f"| {rank} | {q.episode} | {q.duration_s:.1f} | {q.infeasible_share:.0%} | "
            f"{q.mean_f:.3f} | {q.weight_zero_share:.0%} | {q.worst_component or '-'} | "
            f"{q.peak_speed / q.speed_limit:.2f} | {q.workspace_excess * 1000:.1f} |"
        )
    for q in flagged:
        lines += ["", f"## Episode {q.episode}", "", q.sentence() + ".", "",
                  f"![episode {q.episode}]({figures[q.episode]})"]  # fmt: skip
    path = output_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return QualityReport(path, qualities, control)


def _mean(qualities: list[EpisodeQuality], name: str, total: int) -> float:
    """The step-weighted mean of a per-episode share or mean."""
    if not total:
        return 0.0
    return sum(getattr(q, name) * q.length for q in qualities) / total
