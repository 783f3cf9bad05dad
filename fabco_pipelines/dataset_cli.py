"""``fabco-dataset``: record, check, inspect, plot and share FABCO datasets.

Subcommands (``fabco-dataset SUBCOMMAND --help`` for each one's options)::

    fabco-dataset record   --env ENV --condition C --demonstrator SPEC --subject N --episodes M
                           --dynamics DIR_OR_REPO --root OUT [--repo-id NAME]
                           [--start-poses FILE] ...
    fabco-dataset suggest-starts --env ENV --policy DIR --dynamics DIR --demonstrations ROOT
                           --output FILE.json|FILE.csv [--count N] [--candidates M] ...
    fabco-dataset score    --root SRC|--repo-id REPO --dynamics DIR_OR_REPO
                           --pose-key KEY|--joint-positions KEY --output-root OUT
    fabco-dataset report   ROOT --output-dir DIR [--top N]
    fabco-dataset filter   ROOT --output-root OUT [--min-mean-f X] [--max-weight-zero-share Y]
    fabco-dataset validate ROOT|REPO [--endpoint URL] [--revision R]
    fabco-dataset inspect  ROOT
    fabco-dataset plot     ROOT --episode N [--output PNG]
    fabco-dataset push     --root OUT --repo-id user/name [--private] [--endpoint URL]
    fabco-dataset pull     --repo-id user/name [--revision R] --root DIR [--endpoint URL]

Exit status (:func:`fabco_pipelines.cli_support.run_cli`): 0 success, 1 a problem with the
data, the Hub or the files (one line on stderr, or one line per problem for ``validate``;
``--debug`` adds the traceback), 2 a usage error (bad arguments, an invalid repo id or
revision). The commands are thin: the work is done by :mod:`fabco_hub.datasets`,
:mod:`fabco_pipelines.scoring`,
:mod:`fabco_datasets.validation`, :mod:`fabco_datasets.episodes`,
:mod:`fabco_datasets.feedback_figure` and :mod:`fabco_pipelines.recording`; lerobot (slow to
import) is imported only by the subcommands that talk to a Hub or record.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from fabco_datasets.episodes import read_info, read_sidecar
from fabco_datasets.validation import (
    check_valid_dataset,
    load_valid_episodes,
    recording_notes,
    validate_dataset,
)
from fabco_pipelines.cli_support import (
    EXIT_FAILURE,
    EXIT_OK,
    UsageError,
    add_config_arguments,
    config_from_args,
    positive_int,
    run_cli,
)


# ---------------------------------------------------------------------------- handlers
def _push(args: argparse.Namespace) -> int:
    _check_repo_id(args.repo_id)
    root = _existing_dir(args.root)
    from fabco_hub.datasets import push_dataset

    sha = push_dataset(root, args.repo_id, private=args.private, endpoint=args.endpoint)
    print(f"pushed {root} ({_size(root)}) to dataset repo {args.repo_id}")
    print(f"commit {sha} (branch main, tag v3.0)")
    return EXIT_OK


def _pull(args: argparse.Namespace) -> int:
    _check_repo_id(args.repo_id, args.revision)
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

    from fabco_hub.datasets import pull_dataset

    ds = pull_dataset(args.repo_id, args.root, revision=args.revision, endpoint=args.endpoint)
    revision = args.revision or CODEBASE_VERSION
    print(f"pulled {args.repo_id}@{revision} into {args.root} ({_size(Path(args.root))})")
    print(f"commit {ds.revision}")
    return EXIT_OK


def _validate(args: argparse.Namespace) -> int:
    target = Path(args.target)
    if target.is_dir():
        if args.revision is not None or args.endpoint is not None:
            raise UsageError(f"{target} is a local folder: --revision/--endpoint apply to repos")
        return _report(str(target), target)
    _check_repo_id(args.target, args.revision, hint="neither a folder nor a valid repo id")
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

    from fabco_hub.datasets import download_dataset_files

    revision = args.revision or CODEBASE_VERSION
    with tempfile.TemporaryDirectory(prefix="fabco-validate-") as tmp:
        download_dataset_files(args.target, tmp, revision, args.endpoint)
        return _report(f"{args.target}@{revision}", Path(tmp))


def _inspect(args: argparse.Namespace) -> int:
    root = _existing_dir(args.root)
    sidecar = read_sidecar(root)
    fps = read_info(root)["fps"]
    entries = sidecar["episodes"]
    if sidecar.get("kind") == "demonstrations":
        headers = [
            "episode",
            "length",
            "mean f_t",
            "weight",
            "vibration",
            "condition",
            "subject",
            "demo",
        ]
        episodes = load_valid_episodes(root, required=("feasibility", "weight", "haptic.pwm"))
        rows = []
        for ep in episodes:
            entry = entries.get(str(ep["episode_index"]), {})
            rows.append(
                [
                    ep["episode_index"],
                    len(ep["feasibility"]),
                    f"{np.mean(ep['feasibility']):.3f}",
                    f"{np.mean(ep['weight']):.0%}",
                    f"{np.mean(ep['haptic.pwm'] > 0):.0%}",
                    entry.get("condition", "?"),
                    entry.get("subject", "?"),
                    entry.get("demonstration_index", "?"),
                ]
            )
        legend = (
            "weight: share of steps with w_t = 1; vibration: share of steps with haptic.pwm > 0"
        )
    else:
        headers = ["episode", "length", "mean speed (m/s)"]
        episodes = load_valid_episodes(root, required=("observation.state",))
        rows = [
            [ep["episode_index"], len(ep["observation.state"]), f"{_mean_speed(ep, fps):.3f}"]
            for ep in episodes
        ]
        legend = "mean speed: of the tool-centre point, over the episode's steps"
    kind = "demonstrations" if sidecar.get("kind") == "demonstrations" else "robot data"
    frames = sum(int(row[1]) for row in rows)
    print(f"{root}: {kind}, task {sidecar.get('task')}, {len(rows)} episodes, {frames} frames")
    print(_table(headers, rows))
    print(legend)
    return EXIT_OK


def _plot(args: argparse.Namespace) -> int:
    from fabco_datasets.feedback_figure import plot_feedback
    from fabco_envs.tasks import TASKS
    from fabco_feasibility.scores import DEFAULT_KAPPA

    root = _existing_dir(args.root)
    sidecar = read_sidecar(root)
    if sidecar.get("kind") != "demonstrations":
        raise ValueError(f"{root} holds robot data; the feedback figure needs demonstrations")
    episodes = {
        ep["episode_index"]: ep
        for ep in load_valid_episodes(root, required=("feasibility", "feasibility.pose"))
    }
    if args.episode not in episodes:
        raise ValueError(f"{root} has no episode {args.episode} (episodes 0…{len(episodes) - 1})")
    ep = episodes[args.episode]
    entry = sidecar["episodes"].get(str(args.episode), {})
    task = sidecar.get("task")
    workspace = TASKS[task].workspace if task in TASKS else None
    output = (
        Path(args.output)
        if args.output is not None
        else root.parent / "figures" / f"{root.name}_episode{args.episode:03d}.png"
    )
    title = f"{task}, episode {args.episode}"
    if entry:
        title += (
            f" (subject {entry.get('subject')}, {entry.get('condition')}, "
            f"demonstration {entry.get('demonstration_index')})"
        )
    previous, next_start = _session_context(sidecar, episodes, args.episode)
    path = plot_feedback(
        ep["observation.state"],
        ep["feasibility"],
        ep["feasibility.pose"],
        output,
        workspace=workspace,
        title=title,
        fps=int(sidecar.get("fps", 20)),
        kappa=float(entry.get("kappa", DEFAULT_KAPPA)),
        previous_mean_f=previous,
        next_start=next_start,
    )
    print(f"wrote {path}")
    return EXIT_OK


def _record(args: argparse.Namespace) -> int:
    from fabco_pipelines.recording import DemoSummary, SessionConfig, record_session

    if args.repo_id is not None:
        _check_repo_id(args.repo_id)

    def on_demo(s: DemoSummary) -> None:
        flags = [
            name
            for name, on in (
                ("success", s.success),
                ("workspace violation", s.workspace_violation),
                ("obstacle contact", s.obstacle_contact),
            )
            if on
        ]
        line = (
            f"demonstration {s.index:3d}: {s.length:4d} steps, mean f_t {s.mean_f:.3f}, "
            f"vibration {s.vibration_share:4.0%}, {', '.join(flags) or 'no success'}"
        )
        if s.start_pose is not None:
            line += ", started at (" + ", ".join(f"{v:.3f}" for v in s.start_pose[:3]) + ") m"
        print(line + (f", figure {s.figure}" if s.figure is not None else ""), flush=True)

    start_poses = None
    if args.start_poses is not None:
        if args.demonstrator.partition(":")[0] not in ("sim", "lsl"):
            raise UsageError(
                f"--start-poses applies to the sim and lsl demonstrators, not {args.demonstrator}"
            )
        from fabco_envs.start_poses import read_start_poses

        if not Path(args.start_poses).is_file():
            raise UsageError(f"--start-poses {args.start_poses}: no such file")
        start_poses = read_start_poses(args.start_poses, args.env)
        for i, pose in enumerate(start_poses):
            where = ", ".join(f"{v:.3f}" for v in pose[:3])
            print(f"start pose {i}: ({where}) m", flush=True)

    summaries = record_session(
        args.env,
        args.condition,
        args.demonstrator,
        subject=args.subject,
        episodes=args.episodes,
        dynamics=args.dynamics,
        root=Path(args.root),
        repo_id=args.repo_id,
        figures_dir=None if args.figures is None else Path(args.figures),
        **asdict(config_from_args(SessionConfig, args)),
        progress=False,
        on_demo=on_demo,
        start_poses=start_poses,
    )
    print(f"recorded {len(summaries)} demonstration(s) into {args.root}")
    if summaries:
        from fabco_pipelines.recording import session_trend

        history = [*summaries[-1].previous_mean_f, summaries[-1].mean_f]
        print(session_trend(history).sentence())
    return EXIT_OK


def _score(args: argparse.Namespace) -> int:
    from fabco_pipelines.scoring import ScoreConfig, score_dataset

    if (args.root is None) == (args.repo_id is None):
        raise UsageError("name the source: exactly one of --root or --repo-id")
    if (args.pose_key is None) == (args.joint_positions is None):
        raise UsageError("name the tool pose: exactly one of --pose-key or --joint-positions")
    if Path(args.output_root).exists():
        raise UsageError(f"--output-root {args.output_root} exists; name a new folder")
    config = config_from_args(ScoreConfig, args)
    with tempfile.TemporaryDirectory(prefix="fabco-score-") as tmp:
        source = Path(args.root) if args.root is not None else Path(tmp) / "source"
        if args.repo_id is not None:
            _check_repo_id(args.repo_id, args.revision)
            from fabco_hub.datasets import download_dataset_files

            download_dataset_files(args.repo_id, source, args.revision, args.endpoint)
        elif not source.is_dir():
            raise UsageError(f"--root {source}: no such folder")
        scored = score_dataset(
            source,
            args.dynamics,
            args.output_root,
            pose_key=args.pose_key,
            joint_positions=args.joint_positions,
            repo_id=args.new_repo_id,
            config=config,
        )
    if scored.resampled:
        print(
            f"resampled from {scored.fps:g} Hz to the models' {scored.scored_at_fps:g} Hz to "
            "score, and the scores back to the source's frames"
        )
    rows = [
        (index, f"{scored.mean_f[index]:.3f}", f"{scored.weight_zero_share[index]:.0%}")
        for index in sorted(scored.mean_f, key=lambda i: scored.mean_f[i])
    ]
    print(_table(("episode", "mean f_t", "weight 0"), rows))
    print(f"scored {len(rows)} episode(s) into {scored.root}")
    return EXIT_OK


def _quality(args: argparse.Namespace) -> int:
    from fabco_datasets.quality_report import ranked, write_quality_report

    root = _existing_dir(args.root)
    check_valid_dataset(root)
    report = write_quality_report(root, args.output_dir, top=args.top)
    rows = [
        (q.episode, f"{q.infeasible_share:.0%}", f"{q.mean_f:.3f}", q.worst_component or "-")
        for q in ranked(report.qualities)[: args.top]
    ]
    print(_table(("episode", "infeasible", "mean f_t", "least feasible"), rows))
    print(report.length.sentence())
    print(f"report: {report.path}")
    return EXIT_OK


def _filter(args: argparse.Namespace) -> int:
    from fabco_datasets.episode_filter import filter_episodes

    if args.min_mean_f is None and args.max_weight_zero_share is None:
        raise UsageError("give a rule: --min-mean-f and/or --max-weight-zero-share")
    if Path(args.output_root).exists():
        raise UsageError(f"--output-root {args.output_root} exists; name a new folder")
    result = filter_episodes(
        _existing_dir(args.root),
        args.output_root,
        min_mean_f=args.min_mean_f,
        max_weight_zero_share=args.max_weight_zero_share,
        repo_id=args.repo_id,
    )
    for episode, why in sorted(result.dropped.items()):
        print(f"dropped episode {episode}: {why}")
    print(
        f"kept {len(result.kept)} of {len(result.kept) + len(result.dropped)} episodes "
        f"in {result.root} (LeRobot's delete_episodes; the source untouched)"
    )
    return EXIT_OK


def _training_labels(args: argparse.Namespace) -> int:
    from fabco_pipelines.training_labels import write_training_labels

    if Path(args.output_root).exists():
        raise UsageError(f"--output-root {args.output_root} exists; name a new folder")
    result = write_training_labels(_existing_dir(args.root), args.output_root, repo_id=args.repo_id)
    demonstrated = sum(n for n, _ in result.frames.values())
    retimed = sum(n for _, n in result.frames.values())
    print(
        f"wrote the trainer's labels of {len(result.frames)} episodes to {result.root}: "
        f"{retimed} retimed frames from {demonstrated} demonstrated (the source untouched)"
    )
    return EXIT_OK


def _suggest_starts(args: argparse.Namespace) -> int:
    from fabco_dynamics.models import DynamicsModels
    from fabco_envs.start_poses import FORMATS, write_start_poses
    from fabco_hub.models import load_model
    from fabco_pipelines.workflows import reference_paths
    from fabco_policies.model_rollouts import check_models_fit
    from fabco_policies.policy import ChunkingPolicy
    from fabco_policies.start_suggestions import SuggestionConfig, suggest_starts

    output = Path(args.output)
    if output.suffix not in FORMATS:
        raise UsageError(f"--output {output}: write .json or .csv")
    if output.exists() and output.is_dir():
        raise UsageError(f"--output {output} is a folder")
    demonstrations = _existing_dir(args.demonstrations)
    config = config_from_args(SuggestionConfig, args)
    if config.count > config.candidates:
        raise UsageError(f"--count {config.count} exceeds --candidates {config.candidates}")
    policy = load_model(ChunkingPolicy, args.policy, expected_task=args.env)
    models = load_model(DynamicsModels, args.dynamics, expected_task=args.env)
    check_models_fit(policy, models)
    references = reference_paths(demonstrations, args.env)
    found = suggest_starts(policy, models, references, **asdict(config))
    failures = int(found.rollouts.predicted_failure.sum())
    write_start_poses(
        output,
        args.env,
        found.poses,
        {
            "risk": [round(float(r), 4) for r in found.risk],
            "predicted_failure": [bool(r) for r in found.reasons],
            "reasons": [" ".join(r) for r in found.reasons],
        },
    )
    print(
        f"{failures} of {config.candidates} candidate starts predicted to fail; "
        f"wrote {len(found.poses)} start poses to {output}"
    )
    for pose, reasons in zip(found.poses, found.reasons, strict=True):
        where = ", ".join(f"{v:.3f}" for v in pose[:3])
        print(f"  ({where}) m: {', '.join(reasons) or 'predicted to succeed'}")
    return EXIT_OK


# ---------------------------------------------------------------------------- helpers
def _session_context(
    sidecar: dict, episodes: dict[int, dict[str, np.ndarray]], episode: int
) -> tuple[list[float] | None, np.ndarray | None]:
    """The mean f_t of the earlier demonstrations of ``episode``'s session (same condition,
    subject and demonstrator; None without a sidecar entry) and the next one's requested
    start pose (None if it has none)."""
    entries = sidecar["episodes"]
    entry = entries.get(str(episode))
    if not entry or "demonstration_index" not in entry:
        return None, None
    keys = ("condition", "subject", "demonstrator")
    session = {
        e["demonstration_index"]: int(k)
        for k, e in entries.items()
        if all(e.get(key) == entry.get(key) for key in keys) and int(k) in episodes
    }
    index = entry["demonstration_index"]
    previous = [
        float(np.mean(episodes[session[d]]["feasibility"])) for d in sorted(session) if d < index
    ]
    following = entries.get(str(session.get(index + 1, -1)), {})
    start = following.get("start_pose")
    return previous, None if start is None else np.asarray(start, dtype=float)


def _check_repo_id(repo_id: str, revision: str | None = None, hint: str = "") -> None:
    from huggingface_hub.utils import HFValidationError, validate_repo_id

    try:
        validate_repo_id(repo_id)
    except HFValidationError as err:
        raise UsageError(f"{repo_id!r}: {hint or 'invalid repo id'} ({err})") from err
    if revision is not None:
        from fabco_hub.datasets import validate_revision

        try:
            validate_revision(revision)
        except ValueError as err:
            raise UsageError(str(err)) from err


def _existing_dir(path: str) -> Path:
    root = Path(path)
    if not root.is_dir():
        raise UsageError(f"{root}: no such folder")
    return root


def _report(name: str, root: Path) -> int:
    """Validate the dataset at ``root``: its problems, or that it is valid and how it was
    recorded (:func:`~fabco_datasets.validation.recording_notes`)."""
    problems = validate_dataset(root)
    if not problems:
        print(f"{name}: a valid FABCO dataset")
        for note in recording_notes(root):
            print(f"note: {note}")
        return EXIT_OK
    for problem in problems:
        print(problem)
    print(f"{name}: {len(problems)} problem(s)", file=sys.stderr)
    return EXIT_FAILURE


def _size(root: Path) -> str:
    info = read_info(root)
    return f"{info['total_episodes']} episodes, {info['total_frames']} frames"


def _mean_speed(episode: dict[str, np.ndarray], fps: float) -> float:
    """Mean tool-centre-point speed (m/s) over the steps of one episode."""
    positions = episode["observation.state"][:, :3].astype(float)
    if len(positions) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(positions, axis=0), axis=1).mean() * fps)


def _table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A plain-text table: right-aligned columns under a header line."""
    cells = [list(map(str, headers)), *([str(c) for c in row] for row in rows)]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


# ---------------------------------------------------------------------------- parser
def build_parser(
    record_options: bool = True, suggest_options: bool = True, score_options: bool = True
) -> argparse.ArgumentParser:
    """The ``fabco-dataset`` argument parser (each subparser sets ``handler``).

    ``record``'s tuning options come from :class:`fabco_pipelines.recording.SessionConfig`,
    whose module imports lerobot (seconds), ``suggest-starts``' from
    :class:`fabco_policies.start_suggestions.SuggestionConfig` (torch);
    ``record_options=False`` / ``suggest_options=False`` leave them out, for parsing the
    other subcommands fast; likewise ``score_options`` for ``score``'s
    (:class:`fabco_pipelines.scoring.ScoreConfig`).
    """
    parser = argparse.ArgumentParser(
        prog="fabco-dataset",
        description="Record, validate, inspect, plot and share FABCO datasets (LeRobot v3.0).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    def add(
        name: str, handler: Callable[[argparse.Namespace], int], text: str
    ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=text, description=text)
        p.set_defaults(handler=handler)
        return p

    endpoint_help = "Hub URL (default: HF_ENDPOINT or https://huggingface.co)"
    p = add("push", _push, "Push a FABCO dataset to a Hub dataset repo (tagged v3.0).")
    p.add_argument("--root", required=True, help="the dataset folder")
    p.add_argument("--repo-id", required=True, help="user/name of the dataset repo")
    p.add_argument("--private", action="store_true", help="create the repo private")
    p.add_argument("--endpoint", help=endpoint_help)

    p = add("pull", _pull, "Download a FABCO dataset from a Hub dataset repo.")
    p.add_argument("--repo-id", required=True, help="user/name of the dataset repo")
    p.add_argument("--revision", help="branch, tag or commit sha (default: the v3.0 tag)")
    p.add_argument("--root", required=True, help="new (or empty) folder to pull into")
    p.add_argument("--endpoint", help=endpoint_help)

    p = add("validate", _validate, "Check a FABCO dataset: one line per problem, exit 0/1.")
    p.add_argument("target", metavar="ROOT|REPO", help="a dataset folder or a repo user/name")
    p.add_argument("--revision", help="of a repo (default: the v3.0 tag)")
    p.add_argument("--endpoint", help=endpoint_help)

    p = add("inspect", _inspect, "Print a table of the dataset's episodes.")
    p.add_argument("root", metavar="ROOT", help="the dataset folder")

    p = add("plot", _plot, "Save the visual-feedback figure of one demonstration as PNG.")
    p.add_argument("root", metavar="ROOT", help="the dataset folder")
    p.add_argument("--episode", type=int, required=True, help="episode index")
    p.add_argument(
        "--output", help="PNG path (default: ROOT/../figures/<ROOT name>_episodeNNN.png)"
    )

    p = add("record", _record, "Record demonstrations with feasibility feedback.")
    p.add_argument("--env", required=True, help="env id, e.g. fabco/PegInsertion-v0")
    p.add_argument(
        "--condition", required=True, help="feedback: none, visual, haptic or visuo-haptic"
    )
    p.add_argument(
        "--demonstrator",
        required=True,
        help="sim (simulated subject; sim:oracle the earlier model that reads the robot's"
        " limits), scripted (feasible hand-made paths),"
        " replay:FILE_OR_DIR (CSV/NPZ) or lsl:STREAM",
    )
    p.add_argument("--subject", type=int, required=True, help="subject id")
    p.add_argument(
        "--episodes", type=positive_int, required=True, help="demonstrations in the session"
    )
    p.add_argument("--dynamics", required=True, help="dynamics models: folder or Hub repo id")
    p.add_argument("--root", required=True, help="dataset folder (created or resumed)")
    p.add_argument("--repo-id", help="dataset name (default: the folder name)")
    p.add_argument("--figures", help="folder of the feedback PNGs (default: ROOT/../figures)")
    p.add_argument(
        "--start-poses",
        help="JSON/CSV of start poses, one per demonstration (fabco-dataset suggest-starts)",
    )
    if record_options:
        from fabco_pipelines.recording import SessionConfig

        add_config_arguments(p, SessionConfig)
    p = add(
        "score",
        _score,
        "Score a LeRobot dataset made elsewhere for the robot's feasibility: a new dataset "
        "with the feasibility, weight and PWM columns (the source untouched).",
    )
    p.add_argument("--root", help="the source dataset's folder")
    p.add_argument("--repo-id", help="or the source's Hub dataset repo user/name")
    p.add_argument("--revision", help="of --repo-id (default: the v3.0 tag)")
    p.add_argument("--endpoint", help=endpoint_help)
    p.add_argument("--dynamics", required=True, help="dynamics models: folder or Hub repo id")
    p.add_argument(
        "--pose-key", help="feature holding the tool pose x, y, z, roll, pitch, yaw (m, rad)"
    )
    p.add_argument(
        "--joint-positions",
        help="or a feature holding the Panda's 7 joint positions (rad; arm dynamics models)",
    )
    p.add_argument("--output-root", required=True, help="the new dataset's folder (must not exist)")
    p.add_argument("--new-repo-id", help="the new dataset's name (default: its folder's name)")
    if score_options:
        from fabco_pipelines.scoring import ScoreConfig

        add_config_arguments(p, ScoreConfig)
    p = add(
        "report",
        _quality,
        "Rank a scored dataset's episodes by their share of infeasible steps: report.md with "
        "a figure per flagged episode (where, which component, how far past which limit).",
    )
    p.add_argument("root", metavar="ROOT", help="the scored dataset's folder")
    p.add_argument("--output-dir", required=True, help="folder of report.md and the PNGs")
    p.add_argument("--top", type=positive_int, default=10, help="flagged episodes drawn (10)")

    p = add(
        "filter",
        _filter,
        "Keep a scored dataset's feasible episodes in a new dataset (LeRobot's "
        "delete_episodes); prints what was dropped and why.",
    )
    p.add_argument("root", metavar="ROOT", help="the scored dataset's folder")
    p.add_argument("--output-root", required=True, help="the new dataset's folder (must not exist)")
    p.add_argument("--min-mean-f", type=float, help="drop episodes whose mean f_t is below this")
    p.add_argument(
        "--max-weight-zero-share",
        type=float,
        help="drop episodes with a larger share of weight-0 steps (0-1)",
    )
    p.add_argument("--repo-id", help="the new dataset's name (default: its folder's name)")

    p = add(
        "training-labels",
        _training_labels,
        "Write what train.py policy learns by default from a demonstration dataset (poses "
        "retimed to the robot's speed, the commands that trace them, the weights) as a new "
        "dataset for lerobot-train.",
    )
    p.add_argument("root", metavar="ROOT", help="the demonstration dataset's folder")
    p.add_argument("--output-root", required=True, help="the new dataset's folder (must not exist)")
    p.add_argument("--repo-id", help="the new dataset's name (default: its folder's name)")

    p = add(
        "suggest-starts",
        _suggest_starts,
        "Suggest where the next demonstrations should start: the start poses from which the "
        "policy is predicted to fail (rolled out through the dynamics models).",
    )
    p.add_argument("--env", required=True, help="env id, e.g. fabco/PegInsertion-v0")
    p.add_argument("--policy", required=True, help="the trained policy: folder or Hub repo id")
    p.add_argument("--dynamics", required=True, help="dynamics models: folder or Hub repo id")
    p.add_argument(
        "--demonstrations", required=True, help="the demonstration dataset so far (folder)"
    )
    p.add_argument("--output", required=True, help="the start-pose file (.json or .csv)")
    if suggest_options:
        from fabco_policies.start_suggestions import SuggestionConfig

        add_config_arguments(p, SuggestionConfig)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``fabco-dataset`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(
        record_options=command == "record",
        suggest_options=command == "suggest-starts",
        score_options=command == "score",
    )
    return run_cli(parser, lambda args: args.handler(args), argv)


if __name__ == "__main__":
    sys.exit(main())
