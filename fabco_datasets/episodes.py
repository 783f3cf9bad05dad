"""Read FABCO datasets back: the sidecar, and every episode as numpy arrays.

:func:`load_episodes` reads the data parquet files with pyarrow (no ``LeRobotDataset``, no
Hugging Face ``datasets`` cache), only the episodes ``meta/info.json`` counts: an episode of an
interrupted write that is on disk but not yet committed (see :mod:`fabco_datasets.writer`) is
left out. A committed episode missing from the data (indices that do not count 0 … N-1) is
an error, never a silent loss.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as pa_ds

from fabco_datasets.episode_records import read_records, sidecar_from_records
from fabco_datasets.schema import (
    DATA_DIR,
    INFO_PATH,
    LABEL_COLUMNS,
    SIDECAR_FORMAT_VERSION,
    SIDECAR_PATH,
)

NUMERIC_DTYPES = ("float32", "float64", "int32", "int64", "bool")
"""Feature dtypes :func:`load_episodes` returns (FABCO datasets have no images or strings)."""


def read_sidecar(root: str | Path) -> dict:
    """The sidecar ``meta/fabco.json`` of the dataset at ``root`` (format: see ``writer``), or,
    when the file is gone (a dataset written by LeRobot's own editing tools), the sidecar its
    ``fabco.episode`` records give (:mod:`fabco_datasets.episode_records`).

    Raises ``FileNotFoundError`` when there is neither (not a FABCO dataset) and ``ValueError``
    when the file is not a JSON object of ``format_version`` 1 or the records do not make one
    dataset. An old ``task`` id (:data:`fabco_envs.tasks.RENAMED_TASK_IDS`) is read as its new
    one, with a ``FutureWarning``.
    """
    path = Path(root) / SIDECAR_PATH
    if path.is_file():
        try:
            sidecar = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ValueError(f"{path}: not valid JSON ({err})") from err
    else:
        sidecar = _sidecar_from_data(Path(root), path)
    if not isinstance(sidecar, dict) or sidecar.get("format_version") != SIDECAR_FORMAT_VERSION:
        raise ValueError(f"{path}: expected a JSON object with format_version 1")
    sidecar.setdefault("episodes", {})
    if isinstance(sidecar.get("task"), str):
        from fabco_envs.tasks import current_task_id

        sidecar["task"] = current_task_id(sidecar["task"], stacklevel=3)
    return sidecar


def _sidecar_from_data(root: Path, path: Path) -> dict:
    """The sidecar re-derived from the ``fabco.episode`` records, or ``FileNotFoundError``."""
    try:
        info = read_info(root)
    except FileNotFoundError:
        info = None
    try:
        records = None if info is None else read_records(root, info)
        if records is None:
            raise FileNotFoundError(f"{path}: no FABCO sidecar (not a FABCO dataset?)")
        return sidecar_from_records(records)
    except ValueError as err:
        raise ValueError(f"{root}: {err}") from err


def read_info(root: str | Path) -> dict:
    """``meta/info.json`` of the LeRobot dataset at ``root``. Raises ``FileNotFoundError``
    when there is none and ``ValueError`` naming the file when it is not a JSON object with
    ``features``."""
    path = Path(root) / INFO_PATH
    if not path.is_file():
        raise FileNotFoundError(f"{root}: not a LeRobot dataset (no {INFO_PATH})")
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from err
    if not isinstance(info, dict) or not isinstance(info.get("features"), dict):
        raise ValueError(f"{path}: expected a JSON object with 'features'")
    return info


def check_required_columns(
    root: str | Path, required: tuple[str, ...], repo_id: str | None = None
) -> dict:
    """``meta/info.json`` of the dataset at ``root`` after checking it lists the ``required``
    features; raises ``ValueError`` naming those it lacks (and, for FABCO labels, the command
    that adds them)."""
    root = Path(root)
    info = read_info(root)
    if missing := [k for k in required if k not in info["features"]]:
        message = f"dataset {repo_id or root.name} at {root} lacks required columns: " + ", ".join(
            missing
        )
        if labels := [k for k in missing if k in LABEL_COLUMNS]:
            message += (
                f" ({', '.join(labels)} are FABCO labels; `fabco-dataset record` labels"
                " demonstrations)"
            )
        raise ValueError(message)
    return info


def load_episodes(
    root: str | Path,
    repo_id: str | None = None,
    required: tuple[str, ...] = ("observation.state", "action"),
) -> list[dict[str, np.ndarray]]:
    """Every episode of the LeRobot dataset at ``root``, in order, as numpy arrays.

    Each dict maps a feature name to its (T, *shape) array (shape-(1,) features as (T,);
    LeRobot's ``timestamp``, ``frame_index``, ``index``, ``task_index`` included) and
    ``"episode_index"`` to the episode's index (int). ``repo_id`` (default: the folder name)
    only names the dataset in errors. Raises ``ValueError`` listing the ``required`` features
    the dataset lacks.
    """
    root = Path(root)
    name = repo_id or root.name
    info = check_required_columns(root, required, repo_id)
    features = info["features"]
    total = int(info["total_episodes"])
    files = sorted(str(p) for p in root.glob(f"{DATA_DIR}/*/*.parquet"))
    if total == 0 or not files:
        return []
    columns = [k for k, ft in features.items() if ft["dtype"] in NUMERIC_DTYPES]
    table = (
        pa_ds.dataset(files, format="parquet", schema=arrow_schema(features, columns))
        .to_table(columns=columns, filter=pa_ds.field("episode_index") < total)
        .sort_by([("episode_index", "ascending"), ("frame_index", "ascending")])
    )
    arrays = {key: _to_numpy(table[key]) for key in columns}
    episode = arrays.pop("episode_index")
    if missing := sorted(set(range(total)) - set(np.unique(episode).tolist())):
        raise ValueError(
            f"dataset {name} at {root}: {INFO_PATH} counts {total} episodes, but the data has "
            f"no episode {', '.join(map(str, missing))} (episode indices must count 0 … "
            f"{total - 1}; fabco-dataset validate lists the problems)"
        )
    starts = np.flatnonzero(np.diff(episode, prepend=-1))
    stops = np.append(starts[1:], len(episode))
    return [
        {key: values[a:b] for key, values in arrays.items()} | {"episode_index": int(episode[a])}
        for a, b in zip(starts, stops, strict=True)
    ]


def arrow_schema(features: dict, columns: list[str]) -> pa.Schema:
    """The arrow types LeRobot writes ``columns`` of ``features`` (``info.json``) as: a
    scalar for shape (1,), else a fixed-size list. Files that hold variable-size lists of that
    width (what ``merge_datasets`` writes) read as the same type."""
    fields = []
    for key in columns:
        spec = features[key]
        dtype = pa.string() if spec["dtype"] == "string" else pa.from_numpy_dtype(spec["dtype"])
        width = int(np.prod(spec["shape"]))
        fields.append((key, dtype if list(spec["shape"]) == [1] else pa.list_(dtype, width)))
    return pa.schema(fields)


def _to_numpy(column: pa.ChunkedArray) -> np.ndarray:
    """A column as (N,) or, for fixed-size lists, (N, width)."""
    array = column.combine_chunks()
    if pa.types.is_fixed_size_list(array.type):
        return array.flatten().to_numpy().reshape(len(array), array.type.list_size)
    return array.to_numpy()
