"""Push FABCO datasets to, and pull them from, the Hugging Face Hub (or any Hub-compatible server).

Remote layout: the one ``LeRobotDataset.push_to_hub`` (lerobot 0.6) leaves — the dataset
folder on branch ``main``, a dataset card ``README.md``, and the tag ``v3.0``
(``lerobot``'s ``CODEBASE_VERSION``) on that commit, which is the revision LeRobot loads — with
the sidecar ``meta/fabco.json`` among the files. Plain ``LeRobotDataset(repo_id)`` therefore
loads a pushed FABCO dataset; lerobot's own Hub calls use the default endpoint, so for a Hub
other than huggingface.co set ``HF_ENDPOINT`` in the environment before Python starts.

Why ``push_dataset`` performs those steps itself rather than calling
``LeRobotDataset.push_to_hub``: lerobot's method builds ``HfApi()`` without an endpoint (so it
talks to ``huggingface_hub.constants.ENDPOINT``, fixed from ``HF_ENDPOINT`` when
``huggingface_hub`` is imported, and cannot be pointed anywhere else at call time), and it pushes
its card with ``DatasetCard.push_to_hub``, whose validation posts to a hard-coded
``https://huggingface.co/api/validate-yaml``. It has no option to skip the card, so against a
self-hosted Hub, a test server or no internet it fails at the card step, after the data commit.
Here everything goes through one ``HfApi(endpoint=...)``: the data, the sidecar and our card
travel in a single commit (``create_commit`` validates the card's YAML against that same
endpoint), then the ``v3.0`` tag is moved to it. One commit also means a failure never leaves
data without its card.

Hub commits are atomic, so a push interrupted mid-commit leaves the remote at its previous
commit; ``push_dataset`` retries transient failures (connection errors, timeouts, HTTP 5xx) a
bounded number of times and then raises ``HubPushError``. A retried commit is idempotent: files
already on the remote with the same content are skipped. Every request of ``push_dataset`` and
``pull_dataset`` has connect and read timeouts (``timeout``, see
:mod:`fabco_hub.http`), so a Hub that accepts connections and never answers ends in a
one-line error naming the endpoint instead of a hang.

``pull_dataset`` downloads through the ``huggingface_hub`` cache (``HF_HOME``), so with
``HF_HUB_OFFLINE=1`` a revision pulled before is served from the cache.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import json
import logging
import shutil
import tempfile
from collections.abc import Callable, Iterator
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

from huggingface_hub import (
    CommitOperationAdd,
    CommitOperationDelete,
    DatasetCardData,
    HfApi,
)
from huggingface_hub.errors import RevisionNotFoundError
from huggingface_hub.utils import validate_repo_id
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

from fabco_datasets.episodes import read_sidecar
from fabco_datasets.schema import DATA_DIR, EPISODE_RECORD, INFO_PATH, SIDECAR_PATH
from fabco_datasets.validation import validate_dataset
from fabco_hub.http import (
    DEFAULT_MAX_ATTEMPTS,
    HubTimeouts,
    HubUnavailableError,
    bounded,
    endpoint_of,
    retry,
    retrying_snapshot,
    validate_revision,
)

logger = logging.getLogger(__name__)

DATASET_FILE_PATTERNS = ("*.json", "*.parquet", "*.md", "*.safetensors")
"""The only files pushed and pulled: data, metadata, cards, tensors — nothing executable."""
CARD_PATH = "README.md"
KEEP_ON_REMOTE = (".gitattributes",)
"""Remote files a push never deletes (the Hub creates ``.gitattributes`` with the repo)."""


class HubPushError(HubUnavailableError):
    """A push step that still failed after its retries; the message says what the remote holds."""


def push_dataset(
    root: str | Path,
    repo_id: str,
    private: bool = False,
    endpoint: str | None = None,
    token: str | bool | None = None,
    *,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: HubTimeouts | float | None = None,
) -> str:
    """Push the FABCO dataset at ``root`` to the dataset repo ``repo_id``; returns the commit sha.

    The repo is created if needed (``private`` applies only then). Branch ``main`` becomes an
    exact copy of the dataset's files (``DATASET_FILE_PATTERNS``; remote files the dataset no
    longer has are deleted) plus a generated ``README.md`` (see ``dataset_card``), in one
    commit, and the ``v3.0`` tag is moved to that commit. ``endpoint`` defaults to
    huggingface_hub's (``HF_ENDPOINT`` at import time); ``timeout`` caps every request (s, or
    ``HubTimeouts``; default 10 s connect / 60 s read). Raises ``ValueError`` for an invalid
    ``repo_id`` or dataset (before any network call), ``HubPushError`` when a transient failure
    (including a timeout) persists after ``max_attempts`` tries.
    """
    validate_repo_id(repo_id)
    if max_attempts < 1:
        raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
    timeouts = HubTimeouts.of(timeout)
    root = Path(root)
    problems = validate_dataset(root)
    if problems:
        raise ValueError(_problem_report(f"refusing to push {root}", problems))
    files = _dataset_files(root)
    card = dataset_card(root, repo_id)
    api = HfApi(endpoint=endpoint, token=token)

    def commit() -> str:
        info = api.repo_info(repo_id, repo_type="dataset")
        remote = {s.rfilename for s in info.siblings or []}
        stale = sorted(remote - set(files) - {CARD_PATH, *KEEP_ON_REMOTE})
        operations: list[CommitOperationAdd | CommitOperationDelete] = [
            CommitOperationAdd(path_in_repo=path, path_or_fileobj=str(file))
            for path, file in files.items()
        ]
        operations.append(CommitOperationAdd(path_in_repo=CARD_PATH, path_or_fileobj=card.encode()))
        operations += [CommitOperationDelete(path_in_repo=path) for path in stale]
        result = api.create_commit(
            repo_id,
            operations,
            repo_type="dataset",
            commit_message=f"Upload FABCO dataset ({_summary(root)})",
            parent_commit=info.sha,
        )
        return result.oid

    def tag(sha: str) -> None:
        with contextlib.suppress(RevisionNotFoundError):
            api.delete_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        api.create_tag(repo_id, tag=CODEBASE_VERSION, revision=sha, repo_type="dataset")

    def step[T](run: Callable[[], T], what: str, consequence: str) -> T:
        return retry(
            run,
            what,
            endpoint=endpoint,
            timeouts=timeouts,
            max_attempts=max_attempts,
            consequence=consequence,
            error=HubPushError,
        )

    with bounded(timeouts):
        step(
            lambda: api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True),
            f"create the dataset repo {repo_id}",
            "nothing was pushed",
        )
        sha = step(
            commit,
            f"commit to {repo_id}",
            "Hub commits are atomic, so the remote keeps its previous commit",
        )
        step(
            lambda: tag(sha),
            f"tag {repo_id}@{sha} as {CODEBASE_VERSION}",
            f"the data are committed but the {CODEBASE_VERSION} tag may be missing; push again",
        )
    return sha


def download_dataset_files(
    repo_id: str,
    local_dir: str | Path,
    revision: str | None = None,
    endpoint: str | None = None,
    *,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: HubTimeouts | float | None = None,
) -> Path:
    """Download the files of dataset ``repo_id`` at ``revision`` (default: the ``v3.0`` tag)
    into ``local_dir`` as they are, unvalidated (``DATASET_FILE_PATTERNS`` only), within the
    timeouts and wait budget of ``timeout``; returns ``local_dir``. For checking a remote
    dataset without loading it; :func:`pull_dataset` validates and loads. Raises as
    :func:`pull_dataset` does for a bad id or revision and an unreachable Hub."""
    revision = _checked_revision(repo_id, revision)
    timeouts = HubTimeouts.of(timeout)
    with bounded(timeouts):
        _snapshot(repo_id, revision, endpoint, timeouts, max_attempts, "nothing was validated",
                  local_dir=str(local_dir))  # fmt: skip
    return Path(local_dir)


def _checked_revision(repo_id: str, revision: str | None) -> str:
    """``revision`` (default: the ``v3.0`` tag), after checking it and ``repo_id``."""
    validate_repo_id(repo_id)
    revision = CODEBASE_VERSION if revision is None else revision
    validate_revision(revision)
    return revision


def _snapshot(
    repo_id: str,
    revision: str,
    endpoint: str | None,
    timeouts: HubTimeouts,
    max_attempts: int,
    consequence: str,
    **kwargs: Any,
) -> Path:
    """The dataset's files (``DATASET_FILE_PATTERNS``) at ``revision``, downloaded with the
    retries of :func:`retrying_snapshot`; ``kwargs`` go to ``snapshot_download``."""
    return Path(
        retrying_snapshot(
            repo_id,
            f"download {repo_id}@{revision}",
            endpoint=endpoint,
            timeouts=timeouts,
            max_attempts=max_attempts,
            consequence=consequence,
            repo_type="dataset",
            revision=revision,
            allow_patterns=list(DATASET_FILE_PATTERNS),
            **kwargs,
        )
    )


def pull_dataset(
    repo_id: str,
    root: str | Path,
    revision: str | None = None,
    endpoint: str | None = None,
    *,
    token: str | bool | None = None,
    cache_dir: str | Path | None = None,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: HubTimeouts | float | None = None,
) -> LeRobotDataset:
    """Download the FABCO dataset ``repo_id`` at ``revision`` into ``root`` and load it.

    ``revision`` defaults to the ``v3.0`` tag LeRobot loads; a branch, tag or commit sha works.
    Files go through the huggingface_hub cache (``cache_dir``, default ``HF_HOME``'s, so
    offline mode serves revisions pulled before) and are then copied into ``root``, which must
    not exist or be empty; only ``DATASET_FILE_PATTERNS`` are fetched. Raises ``ValueError`` for
    an invalid ``repo_id``/``revision`` (before any network call) or a repo that is not a valid
    FABCO dataset (naming what is missing; ``root`` is then left untouched),
    ``FileExistsError`` for a non-empty ``root``, and ``HubUnavailableError`` when the Hub
    cannot be reached (or does not answer within ``timeout``) in ``max_attempts`` tries and
    the revision is not cached.
    """
    revision = _checked_revision(repo_id, revision)
    timeouts = HubTimeouts.of(timeout)
    root = Path(root)
    if root.exists() and any(root.iterdir()):
        raise FileExistsError(f"{root} is not empty; pull into a new folder")
    with bounded(timeouts), _naming_unsafe_files(repo_id, revision, endpoint, root):
        snapshot = _snapshot(repo_id, revision, endpoint, timeouts, max_attempts,
                             f"nothing was written to {root}", token=token,
                             cache_dir=cache_dir)  # fmt: skip
    problems = validate_dataset(snapshot)
    if problems:
        raise ValueError(_problem_report(f"{repo_id}@{revision} is not a FABCO dataset", problems))
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
    try:
        for path, file in _dataset_files(snapshot, include_card=True).items():
            if not (staging / path).resolve().is_relative_to(staging.resolve()):
                raise ValueError(f"{repo_id}: file {path!r} would be written outside {root}")
            (staging / path).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(file, staging / path)
        if root.exists():
            root.rmdir()
        staging.rename(root)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return LeRobotDataset(repo_id, root=root, revision=snapshot.name)


@contextlib.contextmanager
def _naming_unsafe_files(
    repo_id: str, revision: str, endpoint: str | None, root: Path
) -> Iterator[None]:
    """huggingface_hub refuses a listed file name that would escape the download folder
    (``..``, an absolute path) with a ``ValueError``; say which repo and Hub sent it."""
    try:
        yield
    except ValueError as err:
        if "filename" not in str(err).lower():
            raise
        raise ValueError(
            f"{repo_id}@{revision} at {endpoint_of(endpoint)} lists a file name that is not safe"
            f" to write ({err}); nothing was written to {root}"
        ) from err


def dataset_card(root: str | Path, repo_id: str, license: str = "apache-2.0") -> str:
    """The dataset card (``README.md``) of the FABCO dataset at ``root``, as Markdown.

    YAML metadata as lerobot's card has it (license, tags, ``task_categories: robotics``, the
    parquet data config), then: a summary, how to load it, the features table (dtype, shape,
    names, meaning and units), the per-episode parameters from the sidecar (feedback
    condition, subject, σ_f/κ/γ/τ, dynamics checkpoint), and how the data were made.
    """
    root = Path(root)
    info = json.loads((root / INFO_PATH).read_text())
    sidecar = read_sidecar(root)
    places = []
    if (root / SIDECAR_PATH).is_file():
        places.append(f"in the sidecar [`{SIDECAR_PATH}`]({SIDECAR_PATH})")
    if EPISODE_RECORD in info["features"]:
        places.append(
            f"in the `{EPISODE_RECORD}` column (JSON, the same on every frame of an episode)"
        )
    where_facts = " and ".join(places)
    kind = sidecar["kind"]
    metadata = DatasetCardData(
        license=license,
        tags=["LeRobot", "fabco", "imitation-learning-from-observation", kind],
        task_categories=["robotics"],
        configs=[{"config_name": "default", "data_files": f"{DATA_DIR}/*/*.parquet"}],
    )
    sections = [
        f"---\n{metadata.to_yaml()}\n---",
        f"# {repo_id}",
        f"FABCO {'demonstrations' if kind == 'demonstrations' else 'robot data'} for the task "
        f"`{sidecar['task']}`: {_summary(root)} "
        f"at {info['fps']} Hz (robot type `{info.get('robot_type')}`), in the LeRobot dataset "
        f"format {info['codebase_version']}. Per-episode facts that LeRobot has no column for are "
        f"{where_facts}.",
        "## Loading\n\n```python\n"
        "from fabco_hub.datasets import pull_dataset\n\n"
        f'ds = pull_dataset("{repo_id}", root="data/{repo_id.split("/")[-1]}")\n\n'
        "# or with plain LeRobot (the v3.0 tag):\n"
        "from lerobot.datasets import LeRobotDataset\n\n"
        f'ds = LeRobotDataset("{repo_id}")\n```',
        "## Features\n\n" + _features_table(info["features"], kind),
        "## Episodes\n\n" + _episodes_table(sidecar["episodes"], kind),
        "## How the data were made\n\n" + _provenance(kind),
        "## Method\n\nK. Takahashi, H. Sasaki, T. Matsubara, *Feasibility-aware Imitation "
        "Learning from Observation with Multimodal Feedback* (FABCO).",
    ]
    return "\n\n".join(sections) + "\n"


_MEANINGS = {
    "observation.state": "pose of the tool-centre point (peg tip) in the world frame: x, y, z "
    "(m), roll, pitch, yaw (rad, scipy `xyz` Euler angles)",
    "observation.environment_state": "task target in the world frame (m): the goal vial's mouth "
    "(peg insertion) or the circle's centre (circle tracing); constant within a task",
    "feasibility": "overall feasibility f_t in [0, 1] of the transition p_t → p_{t+1}, "
    "aggregated over the six pose components",
    "feasibility.pose": "pose-level feasibility f_{t,d} = exp(-|p̃_{t+1,d} − p_{t+1,d}| / σ_f,d) "
    "in [0, 1], one per pose component",
    "weight": "training weight w_t in {0, 1}: the episode's weight times 1[f_t ≥ κ]",
    "haptic.pwm": "vibration duty s_PWM in [0, 1]: 0 if 1 − f_t < τ, else 1 − f_t",
    "fabco.episode": "the episode's FABCO record (JSON, the same on every frame): the "
    "dataset's task, rate and robot limits and the episode's sidecar entry, so that LeRobot's "
    "own editing tools keep them",
    "timestamp": "time since the episode's start (s)",
    "frame_index": "frame number within the episode",
    "episode_index": "episode number",
    "index": "frame number within the dataset",
    "task_index": "row of `meta/tasks.parquet`",
}
_ACTION_MEANING = {
    "demonstrations": "twist estimated by the inverse dynamics model, f_IDM(p_{t-1}, p_t, "
    "p_{t+1}) (m/s, rad/s)",
    "robot": "commanded twist of the tool-centre point (m/s, rad/s)",
}


def _cell(value: object) -> str:
    if isinstance(value, list):
        value = ", ".join(str(v) for v in value)
    return str(value).replace("|", "\\|")


def _features_table(features: dict, kind: str) -> str:
    rows = ["| column | dtype | shape | names | meaning |", "|---|---|---|---|---|"]
    for key, spec in features.items():
        meaning = _cell(_ACTION_MEANING[kind] if key == "action" else _MEANINGS.get(key, ""))
        names = _cell(spec.get("names")) if spec.get("names") else ""
        shape = _cell(spec.get("shape"))
        rows.append(f"| `{key}` | {spec.get('dtype')} | ({shape}) | {names} | {meaning} |")
    return "\n".join(rows)


def _episodes_table(episodes: dict, kind: str) -> str:
    columns: list[str] = []
    for entry in episodes.values():
        columns += [k for k in entry if k not in columns]
    rows = [
        "| episode | " + " | ".join(columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    for key, entry in sorted(episodes.items(), key=lambda item: int(item[0])):
        rows.append(f"| {key} | " + " | ".join(_cell(entry.get(c, "")) for c in columns) + " |")
    if kind != "demonstrations":
        return "\n".join(rows)
    legend = (
        "σ_f (`sigma_f`): feasibility scale, m for x, y, z and rad for roll, pitch, yaw (one "
        "value, or one per component); κ (`kappa`): step-weight threshold on f_t; γ (`gamma`): "
        "an episode gets weight 0 when f_t < κ for γ or more consecutive steps; τ (`tau`): "
        "haptic threshold on 1 − f_t; `dynamics`: the dynamics-model checkpoint (path or Hub "
        "repo) used for labelling."
    )
    return "\n".join(rows) + "\n\n" + legend


def _provenance(kind: str) -> str:
    versions = ", ".join(
        f"{package} {importlib.metadata.version(package)}"
        for package in ("fabco", "lerobot", "huggingface_hub")
    )
    if kind == "demonstrations":
        text = (
            "A demonstrator (a person, or a simulated one) moved the hand-held demonstration "
            "interface (no robot in the loop); "
            "its poses p_t were recorded at the dataset rate, with the feedback condition given "
            "per episode. Each transition was then labelled with the robot's learned dynamics: "
            "the inverse dynamics model guessed the action a_t = f_IDM(p_{t-1}, p_t, p_{t+1}), "
            "the forward dynamics model replayed it, p̃_{t+1} = f_FDM(p_t, a_t), and the "
            "mismatch with the demonstrated p_{t+1} gave the feasibility f_{t,d} and f_t. "
            "Step weights are 1[f_t ≥ κ]; an episode whose longest run of zero step weights "
            "reaches γ gets weight 0; the haptic duty follows τ. BCO-style training uses `action` "
            "as the target and `weight` as the per-step loss weight."
        )
    else:
        text = (
            "The robot tracked random reference trajectories (splines) with a tracking "
            "controller; every frame records the pose reached and the twist commanded. These "
            "data train the inverse and forward dynamics models used to label demonstrations."
        )
    return f"{text}\n\nPushed with {versions}."


def _dataset_files(root: Path, include_card: bool = False) -> dict[str, Path]:
    """``{path in repo: file}`` of the dataset's files matching ``DATASET_FILE_PATTERNS``.

    Hidden paths (``.cache/`` of huggingface_hub, ``.git/``) are never included, nor is a local
    ``README.md`` unless ``include_card``.
    """
    files = {}
    for file in sorted(root.rglob("*")):
        path = file.relative_to(root).as_posix()
        if not file.is_file() or any(part.startswith(".") for part in path.split("/")):
            continue
        if path == CARD_PATH and not include_card:
            continue
        if any(fnmatch(path, pattern) for pattern in DATASET_FILE_PATTERNS):
            files[path] = file
        else:
            logger.warning("not part of the dataset, skipped: %s", path)
    return files


def _summary(root: Path) -> str:
    info = json.loads((root / INFO_PATH).read_text())
    episodes, frames = info["total_episodes"], info["total_frames"]
    return f"{episodes} episode{'s' * (episodes != 1)}, {frames} frame{'s' * (frames != 1)}"


def _problem_report(headline: str, problems: list[str]) -> str:
    return headline + ":\n" + "\n".join(f"  - {p}" for p in problems)
