"""Write FABCO datasets (LeRobot v3.0 + the ``meta/fabco.json`` sidecar), crash-safely.

:class:`FabcoDatasetWriter` is the one place that writes FABCO datasets; it goes through
lerobot's own ``LeRobotDataset`` (``create``, ``resume``, ``add_frame``, ``save_episode``,
``finalize``), so what it writes loads with plain ``LeRobotDataset(repo_id, root=root)``.

Sidecar ``meta/fabco.json`` (``format_version`` 1)::

    {
      "format_version": 1,
      "kind": "robot" | "demonstrations" | "labels",
      "task": "fabco/PegInsertion-v0",          # the env id
      "fps": 20,
      "robot_limits": {...},                     # fabco_envs.RobotLimits.to_dict()
      "episodes": {"0": {...}, "1": {...}}       # one entry per dataset episode
    }

Per-episode entries are the ``episode_meta`` given to :meth:`FabcoDatasetWriter.write_episode`.
Each one is also written, with the fields above but ``episodes``, into every frame of its
episode as the ``fabco.episode`` record (:mod:`fabco_datasets.episode_records`), so a dataset
edited by LeRobot's own tools, which drop the sidecar, still has it; a dataset created
without that column is appended to without it.
For demonstrations they hold ``condition`` (feedback condition), ``subject``,
``demonstrator``, ``demonstration_index``, ``sigma_f``, ``kappa``, ``gamma``, ``tau``,
``aggregation`` and ``dynamics`` (path or repo id of the dynamics models); the writer requires
the keys :data:`fabco_datasets.validation.DEMO_EPISODE_KEYS` checks. Robot-data entries hold
what reproduces the episode (see :mod:`fabco_datasets.robot_recording`); training-label
entries, the demonstration's entry and where it came from (see
:mod:`fabco_pipelines.training_labels`).

Crash safety. lerobot 0.6.1 keeps a ``pyarrow.ParquetWriter`` open on the current data file
and on the current ``meta/episodes`` file until ``finalize()``; a parquet file without its
footer is unreadable, and lerobot's reader globs *every* ``data/*/*.parquet`` and
``meta/episodes/*/*.parquet``, so one unfinished file makes the whole dataset fail to load.
``resume()`` never appends to an existing file: it starts the next data file and the next
episodes file (``update_chunk_file_indices``), so finalize + resume per commit gives one
data file and one episodes file per commit (one episode, or a batch with
:meth:`FabcoDatasetWriter.write_episodes`). ``info.json``, ``stats.json`` and
``tasks.parquet`` are rewritten in place (not atomically) by ``save_episode``.

So each episode is first written by lerobot into a staging copy, ``<root>/.fabco-staging``
(hidden: lerobot's globs and the Hub push skip it), holding copies of ``info.json``,
``stats.json``, ``tasks.parquet`` and the last ``meta/episodes`` file (all ``resume`` reads to
place the next episode), then ``save_episode()`` + ``finalize()`` there, then the updated
sidecar is put beside them, and then a journal ``COMMIT.json`` listing the files to move is
written atomically. The commit moves them into ``root`` with ``os.replace``: the new data file,
the new episodes file, ``tasks.parquet``, ``stats.json``, the sidecar and last ``info.json``
(the commit point: lerobot counts episodes from it). Every state between those renames loads
with plain lerobot (at worst an extra, complete, not yet counted episode is on disk). A killed
process leaves the episodes committed before it loadable.

Reconcile rule (at :meth:`FabcoDatasetWriter.open` and before each episode): a staging folder
*with* its journal is rolled forward (the remaining renames are done; they are idempotent); one
*without* a journal is an episode that was never committed and is deleted. After that, sidecar
entries for episodes the dataset does not have (index >= ``total_episodes``) are dropped;
dataset episodes without a sidecar entry cannot come from a crash (the sidecar is committed
before ``info.json``) and make ``open`` refuse the dataset.

Durable against process crashes (SIGKILL) and power loss: every staged file is ``fsync``-ed
before the journal is written, the journal (and every JSON file written atomically) is
``fsync``-ed before its rename and its folder after it, and each commit rename is followed by
an ``fsync`` of the destination folder, so the renames reach the disk in journal order and
``info.json`` (the commit point) never lands before the files it counts.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Literal

import datasets
import lerobot.datasets.dataset_writer as lerobot_dataset_writer
import numpy as np
from datasets.features.features import require_storage_embed
from lerobot.datasets import LeRobotDataset
from lerobot.utils.utils import SuppressProgressBars

from fabco_datasets.episode_records import AGREED_FIELDS, episode_record
from fabco_datasets.episodes import read_sidecar
from fabco_datasets.schema import (
    DATA_DIR,
    DEFAULT_COLUMNS,
    DEFAULT_TASKS_PATH,
    EPISODE_RECORD,
    EPISODE_RECORD_FEATURE,
    EPISODES_DIR,
    INFO_PATH,
    SCHEMAS,
    SIDECAR_FORMAT_VERSION,
    SIDECAR_PATH,
    STATS_PATH,
)
from fabco_datasets.validation import (
    BINARY_COLUMNS,
    DEMO_EPISODE_KEYS,
    MIN_EPISODE_LENGTH,
    UNIT_INTERVAL_COLUMNS,
)
from fabco_envs.closing import Closing
from fabco_envs.robot import RobotLimits

logger = logging.getLogger(__name__)

Kind = Literal["robot", "demonstrations", "labels"]
KINDS = ("robot", "demonstrations", "labels")
"""The kinds this writer writes (a ``scored`` dataset is LeRobot's ``add_features``')."""
STAGING_DIR = ".fabco-staging"
JOURNAL = "COMMIT.json"
NO_VIDEO_BACKEND = "pyav"
"""Passed as ``video_backend`` so lerobot does not probe torchcodec (and warn) per episode;
FABCO datasets have no videos."""
_EMBEDDING_LOCK = threading.Lock()


class FabcoDatasetWriter(Closing):
    """Appends episodes to one FABCO dataset folder; use :meth:`open`, then close (or ``with``)."""

    def __init__(self, root: Path, repo_id: str, kind: Kind, lock_fd: int) -> None:
        self.root = root
        self.repo_id = repo_id
        self.kind = kind
        self._lock_fd: int | None = lock_fd
        # A dataset written before episodes carried their record is appended to as it is.
        self._records = EPISODE_RECORD in _read_json(root / INFO_PATH)["features"]

    @classmethod
    def open(
        cls,
        root: str | Path,
        repo_id: str,
        kind: Kind,
        *,
        task: str,
        robot_limits: dict | RobotLimits,
        fps: int = 20,
        robot_type: str = "fabco_sim",
    ) -> FabcoDatasetWriter:
        """Create the dataset at ``root`` (absent or an empty folder), or resume appending to it.

        ``task`` is the env id, ``fps`` the frame rate (Hz), ``robot_limits`` the robot's limits
        (``RobotLimits`` or its ``to_dict()``). An existing dataset must have the same features,
        fps, kind, task and robot limits, else ``ValueError`` names what differs and nothing is
        written; a folder that is not a FABCO LeRobot dataset is refused the same way. Raises
        ``RuntimeError`` if another writer holds the folder.
        """
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(map(repr, KINDS))}, got {kind!r}")
        if isinstance(robot_limits, RobotLimits):
            robot_limits = robot_limits.to_dict()
        limits = _json_roundtrip(robot_limits)
        root = Path(root)
        if not root.exists() or (root.is_dir() and not any(root.iterdir())):
            sidecar = {
                "format_version": SIDECAR_FORMAT_VERSION,
                "kind": kind,
                "task": task,
                "fps": fps,
                "robot_limits": limits,
                "episodes": {},
            }
            features = {**SCHEMAS[kind], EPISODE_RECORD: EPISODE_RECORD_FEATURE}
            _create(root, repo_id, features, fps, robot_type, sidecar)
        else:
            _check_compatible(root, kind, task, fps, limits)
        writer = cls(root, repo_id, kind, _lock(root))
        try:
            writer._recover()
        except BaseException:
            writer.close()
            raise
        return writer

    @property
    def num_episodes(self) -> int:
        """Number of episodes in the dataset (committed ones)."""
        return int(_read_json(self.root / INFO_PATH)["total_episodes"])

    def write_episode(
        self, frames: dict[str, np.ndarray], task_text: str, episode_meta: dict
    ) -> int:
        """Append one episode; returns its index. Durable (committed) when this returns.

        ``frames`` maps every feature of the kind's schema to a (T, *shape) array (shape-(1,)
        features may be (T,)), T >= 2, finite; ``task_text`` is LeRobot's task string;
        ``episode_meta`` (JSON-serialisable) goes to the sidecar. Everything is checked before
        anything is written: a bad episode raises ``ValueError`` and writes nothing.
        """
        return self.write_episodes([(frames, task_text, episode_meta)])[0]

    def write_episodes(
        self, episodes: Sequence[tuple[dict[str, np.ndarray], str, dict]]
    ) -> list[int]:
        """Append several episodes, each ``(frames, task_text, episode_meta)`` as for
        :meth:`write_episode`, in one commit (all of them or none); returns their indices.

        One commit costs about as much as one episode's (lerobot's resume and finalize, the
        fsyncs), so batching many short episodes (robot data) saves most of the writing time.
        Everything is checked before anything is written.
        """
        if self._lock_fd is None:
            raise RuntimeError("write_episode() on a closed FabcoDatasetWriter")
        if not episodes:
            return []
        checked = []
        for frames, task_text, episode_meta in episodes:
            arrays = _check_frames(frames, SCHEMAS[self.kind], self.kind)
            _check_meta(task_text, episode_meta, self.kind)
            checked.append((arrays, task_text))
        self._recover()
        sidecar = read_sidecar(self.root)
        dataset = {key: sidecar.get(key) for key in AGREED_FIELDS}
        first = self.num_episodes
        indices = list(range(first, first + len(episodes)))
        for index, (arrays, _), (*_, episode_meta) in zip(indices, checked, episodes, strict=True):
            entry = _json_roundtrip(episode_meta)
            sidecar["episodes"][str(index)] = entry
            if self._records:
                length = len(next(iter(arrays.values())))
                arrays[EPISODE_RECORD] = np.full(length, episode_record(dataset, entry), object)
        staging = self.root / STAGING_DIR
        try:
            moves = self._stage(staging, checked, sidecar)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        for rel in moves:
            _fsync(staging / rel)
        _fsync_tree_dirs(staging)
        journal = {"episode_index": first, "episodes": len(indices), "moves": moves}
        _write_json_atomic(staging / JOURNAL, journal)
        self._recover()
        return indices

    def close(self) -> None:
        """Release the folder (idempotent). Every written episode is already committed."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def _stage(
        self, staging: Path, episodes: list[tuple[dict[str, np.ndarray], str]], sidecar: dict
    ) -> list[str]:
        """Write the episodes (checked arrays, task text) into ``staging`` with lerobot; return
        the files to move, in order."""
        (staging / EPISODES_DIR).mkdir(parents=True)
        copied = [INFO_PATH, STATS_PATH, DEFAULT_TASKS_PATH]
        last_episodes = sorted((self.root / EPISODES_DIR).glob("*/*.parquet"))[-1:]
        copied += [p.relative_to(self.root).as_posix() for p in last_episodes]
        for rel in copied:
            if (self.root / rel).exists():
                (staging / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(self.root / rel, staging / rel)
        dataset = LeRobotDataset.resume(self.repo_id, root=staging, video_backend=NO_VIDEO_BACKEND)
        for arrays, task_text in episodes:
            length = len(next(iter(arrays.values())))
            for t in range(length):
                dataset.add_frame(
                    {key: values[t] for key, values in arrays.items()} | {"task": task_text}
                )
            with SuppressProgressBars(), _without_image_embedding(dataset.features):
                dataset.save_episode()
        dataset.finalize()
        _write_json_atomic(staging / SIDECAR_PATH, sidecar)
        new = sorted(
            p.relative_to(staging).as_posix()
            for p in [
                *staging.glob(f"{DATA_DIR}/*/*.parquet"),
                *staging.glob(f"{EPISODES_DIR}/*/*.parquet"),
            ]
        )
        new = [rel for rel in new if rel not in copied]
        return [*new, DEFAULT_TASKS_PATH, STATS_PATH, SIDECAR_PATH, INFO_PATH]

    def _recover(self) -> None:
        """Apply the reconcile rule of the module docstring to ``root``."""
        staging = self.root / STAGING_DIR
        journal = staging / JOURNAL
        if journal.is_file():
            for rel in _read_json(journal)["moves"]:
                if (staging / rel).exists():
                    (self.root / rel).parent.mkdir(parents=True, exist_ok=True)
                    os.replace(staging / rel, self.root / rel)
                    _fsync((self.root / rel).parent)
        if staging.exists():
            if not journal.is_file():
                logger.warning("discarding an episode that was not committed: %s", staging)
            shutil.rmtree(staging)
        total = self.num_episodes
        sidecar = read_sidecar(self.root)
        episodes = sidecar["episodes"]
        extra = sorted(int(k) for k in episodes if int(k) >= total)
        missing = [i for i in range(total) if str(i) not in episodes]
        if missing:
            raise ValueError(
                f"{self.root}: episodes {missing} have no entry in {SIDECAR_PATH}; the sidecar "
                "was edited or replaced, so this writer will not append to the dataset"
            )
        if extra:
            logger.warning("%s: dropping sidecar entries of absent episodes %s", self.root, extra)
            sidecar["episodes"] = {k: v for k, v in episodes.items() if int(k) < total}
            _write_json_atomic(self.root / SIDECAR_PATH, sidecar)


@contextlib.contextmanager
def _without_image_embedding(features: dict[str, dict]) -> Iterator[None]:
    """Let lerobot's ``save_episode`` skip ``embed_images`` when ``features`` (LeRobot's
    feature dicts) hold no image or video.

    lerobot 0.6 maps datasets' ``embed_table_storage`` over an episode row by row to embed
    image bytes; on a table without image features it returns every row unchanged, at a
    Python call per frame (most of an episode's write time). The written files are the same
    either way (``tests/fabco_datasets/test_writer.py``). The stand-in still embeds any
    dataset that needs it (``datasets``' own ``require_storage_embed``), so another thread's
    ``save_episode`` of an image dataset in the meantime is unaffected."""
    if any(f["dtype"] in ("image", "video") for f in features.values()):
        yield
        return
    with _EMBEDDING_LOCK:
        embed = lerobot_dataset_writer.embed_images

        def embed_where_needed(dataset: datasets.Dataset) -> datasets.Dataset:
            if any(require_storage_embed(f) for f in dataset.features.values()):
                return embed(dataset)
            return dataset

        lerobot_dataset_writer.embed_images = embed_where_needed
        try:
            yield
        finally:
            lerobot_dataset_writer.embed_images = embed


def _create(
    root: Path, repo_id: str, features: dict, fps: int, robot_type: str, sidecar: dict
) -> None:
    """An empty dataset + sidecar at ``root``, built beside it and renamed into place."""
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=root.parent, prefix=f".{root.name}.creating-"))
    try:
        dataset = LeRobotDataset.create(
            repo_id,
            fps=fps,
            features=features,
            root=tmp / "dataset",
            robot_type=robot_type,
            use_videos=False,
            video_backend=NO_VIDEO_BACKEND,
        )
        dataset.finalize()
        _write_json_atomic(tmp / "dataset" / SIDECAR_PATH, sidecar)
        for file in (tmp / "dataset").rglob("*"):
            if file.is_file():
                _fsync(file)
        _fsync_tree_dirs(tmp / "dataset")
        os.replace(tmp / "dataset", root)
        _fsync(root.parent)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _check_compatible(root: Path, kind: str, task: str, fps: int, limits: dict) -> None:
    """Raise ``ValueError`` unless ``root`` is a FABCO dataset with these properties."""
    if not (root / INFO_PATH).is_file():
        raise ValueError(f"{root} exists and is not a LeRobot dataset (no {INFO_PATH})")
    info = _read_json(root / INFO_PATH)
    try:
        sidecar = read_sidecar(root)
    except FileNotFoundError:
        raise ValueError(
            f"{root} is a LeRobot dataset but not a FABCO one (no {SIDECAR_PATH}, no "
            f"{EPISODE_RECORD} column)"
        ) from None
    differences = []
    for name, found, wanted in (
        ("kind", sidecar.get("kind"), kind),
        ("task", sidecar.get("task"), task),
        ("fps", sidecar.get("fps"), fps),
        ("fps in info.json", info.get("fps"), fps),
        ("robot_limits", sidecar.get("robot_limits"), limits),
    ):
        if found != wanted:
            differences.append(f"{name}: dataset has {found!r}, asked for {wanted!r}")
    schema = SCHEMAS[kind]
    if EPISODE_RECORD in info.get("features", {}):
        schema = {**schema, EPISODE_RECORD: EPISODE_RECORD_FEATURE}
    differences += _feature_differences(info.get("features", {}), schema)
    if differences:
        raise ValueError(f"{root}: existing dataset differs; " + "; ".join(differences))


def _feature_differences(found: dict, schema: dict) -> list[str]:
    """What differs between ``info.json`` features and ``schema`` (LeRobot's columns aside)."""
    present = {k: v for k, v in found.items() if k not in DEFAULT_COLUMNS}
    differences = []
    if missing := [k for k in schema if k not in present]:
        differences.append(f"features missing: {', '.join(missing)}")
    if extra := [k for k in present if k not in schema]:
        differences.append(f"extra features: {', '.join(extra)}")
    for key in schema.keys() & present.keys():
        for field in ("dtype", "shape", "names"):
            have, want = present[key].get(field), schema[key][field]
            if field == "shape":
                have, want = list(have or []), list(want)
            if have != want:
                differences.append(f"{key} {field}: dataset has {have}, schema has {want}")
    return differences


def _check_frames(frames: dict[str, np.ndarray], schema: dict, kind: str) -> dict[str, np.ndarray]:
    """``frames`` as float32 arrays of shape (T, *shape), or ``ValueError`` saying what is wrong."""
    if missing := [k for k in schema if k not in frames]:
        raise ValueError(f"episode lacks features: {', '.join(missing)}")
    if extra := [k for k in frames if k not in schema]:
        raise ValueError(f"episode has features not in the {kind} schema: {', '.join(extra)}")
    arrays, lengths = {}, set()
    for key, spec in schema.items():
        values = np.asarray(frames[key])
        shape = tuple(spec["shape"])
        if shape == (1,) and values.ndim == 1:
            values = values[:, None]
        if values.ndim != 1 + len(shape) or values.shape[1:] != shape:
            raise ValueError(
                f"{key}: shape {values.shape}, expected (T, {', '.join(map(str, shape))})"
            )
        if not np.issubdtype(values.dtype, np.number) or np.iscomplexobj(values):
            raise ValueError(f"{key}: dtype {values.dtype} is not real-valued")
        with np.errstate(over="ignore"):
            values = values.astype(np.float32)
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values).reshape(len(values), -1).all(axis=1))[0])
            raise ValueError(f"{key}: non-finite value (NaN/inf, or beyond float32) at frame {bad}")
        if key in UNIT_INTERVAL_COLUMNS and (values.min() < 0 or values.max() > 1):
            raise ValueError(f"{key}: values must lie in [0, 1]")
        if key in BINARY_COLUMNS and not np.all((values == 0) | (values == 1)):
            raise ValueError(f"{key}: values must be 0 or 1")
        arrays[key] = values
        lengths.add(len(values))
    if len(lengths) != 1:
        raise ValueError(f"features have different numbers of frames: {sorted(lengths)}")
    if (length := lengths.pop()) < MIN_EPISODE_LENGTH:
        raise ValueError(f"episode has {length} frame(s); at least {MIN_EPISODE_LENGTH} needed")
    return arrays


def _check_meta(task_text: str, episode_meta: dict, kind: str) -> None:
    if not isinstance(task_text, str) or not task_text:
        raise ValueError(f"task_text must be a non-empty string, got {task_text!r}")
    if not isinstance(episode_meta, dict):
        raise ValueError(f"episode_meta must be a dict, got {type(episode_meta).__name__}")
    try:
        json.dumps(episode_meta, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"episode_meta is not JSON-serialisable (finite numbers only): {err}"
        ) from err
    if kind == "demonstrations" and (
        missing := [k for k in DEMO_EPISODE_KEYS if k not in episode_meta]
    ):
        raise ValueError(f"demonstration episode_meta lacks: {', '.join(missing)}")


def _lock(root: Path) -> int:
    """An exclusive ``flock`` on the folder (released when closed or when the process dies)."""
    fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RuntimeError(f"{root} is open in another FabcoDatasetWriter") from None
    return fd


def _json_roundtrip(value: object) -> object:
    """``value`` as it reads back from JSON (tuples become lists), to compare with the sidecar."""
    return json.loads(json.dumps(value))


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def _write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as JSON to ``path`` via a temporary file and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, allow_nan=False))
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _fsync(path: Path) -> None:
    """Flush ``path`` (a file, or a folder's entries) to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree_dirs(root: Path) -> None:
    """``fsync`` every folder under ``root`` and ``root`` itself (new entries made durable)."""
    for folder in sorted((p for p in root.rglob("*") if p.is_dir()), reverse=True):
        _fsync(folder)
    _fsync(root)
