"""Checks that a folder holds a well-formed FABCO dataset (LeRobot v3.0 + sidecar).

``validate_dataset(root)`` reads ``meta/info.json``, the data parquet files (with pyarrow,
independently of lerobot's reader), ``meta/episodes/`` and the sidecar ``meta/fabco.json``, and
returns the problems it finds as human-readable strings, each starting with the file (or
folder) it is in; an empty list means the dataset is fine, and then it loads in full with plain
``LeRobotDataset`` and with :func:`~fabco_datasets.episodes.load_episodes`. Checked:

- loading: ``info.json``'s fields typed as LeRobot writes them (``codebase_version`` of the
  major version lerobot reads, ``total_tasks`` the rows of ``meta/tasks.parquet``, features
  with a dtype and a shape) and accepted by lerobot's ``DatasetInfo``; each data file has
  exactly ``info.json``'s features as columns, with the schema's arrow types; ``meta/stats.json``
  absent or a JSON object; a list column may be a variable-size list type (what LeRobot's
  ``merge_datasets`` writes) if every list has the feature's width;

- schema: the columns of ``DEMO_FEATURES`` (sidecar kind ``"demonstrations"``),
  ``ROBOT_FEATURES`` (kind ``"robot"``), ``LABELS_FEATURES`` (kind ``"labels"``, the trainer's
  labels) or ``SCORED_FEATURES`` (kind ``"scored"``: a dataset
  made elsewhere, whose other features are not checked) and LeRobot's default columns are
  present, with the schema's dtype, shape and names, in ``info.json`` and in the data files;
- values: no nulls, NaN or inf; ``feasibility``, ``feasibility.pose`` and ``haptic.pwm`` in
  [0, 1]; ``weight`` in {0, 1};
- episodes: at least 2 frames each, ``frame_index`` counting 0, 1, …, timestamps stepping by
  1/fps (within LeRobot's default tolerance), ``index`` counting 0 … N-1, totals and episode
  lengths matching ``info.json`` and ``meta/episodes/``;
- sidecar: the file ``meta/fabco.json``, or, where LeRobot's editing tools dropped it, the one
  the data's ``fabco.episode`` records give (they must agree on task, fps, kind and robot
  limits; :mod:`fabco_datasets.episode_records`); a file beside records must give their
  task, fps, kind and robot limits; ``format_version`` 1, a known ``kind`` that fits the
  columns (robot data have no demonstration columns), a ``task``, ``fps`` equal to
  ``info.json``'s, exactly one entry per dataset episode (keys are the episode indices as
  strings) and, for demonstrations, each entry's ``condition``, ``subject``,
  ``demonstration_index``, ``sigma_f`` (> 0, a scalar or one per pose component), ``kappa``
  and ``tau`` (in [0, 1]), ``gamma`` (an integer ≥ 1) and ``dynamics``;
- consistency (see :func:`_check_consistency`): a scored dataset's scores fit together as
  the demonstrations' do (below), at the source's own rate; otherwise the task is a FABCO
  env id whose control rate
  is ``info.json``'s fps and whose target is ``observation.environment_state``; states lie in
  the task's observation volume (robot data: in the robot's reachable box) with angles in
  [-π, π] and steps no faster than a person or the robot moves; actions of plausible size;
  for demonstrations, ``feasibility`` is the aggregate (min for the ``fabco`` estimator, mean
  for ``paper``) of ``feasibility.pose``, and ``weight`` and ``haptic.pwm`` are what f_t, κ, γ
  and τ of the episode's sidecar entry give.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import packaging.version
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
from lerobot.datasets.utils import DatasetInfo

from fabco_datasets.episode_records import AGREED_FIELDS, read_records, sidecar_from_records
from fabco_datasets.episodes import (
    arrow_schema,
    check_required_columns,
    load_episodes,
    read_sidecar,
)
from fabco_datasets.schema import (
    DATA_DIR,
    DEFAULT_COLUMNS,
    DEFAULT_FEATURES,
    DEFAULT_TASKS_PATH,
    DEMO_FEATURES,
    EPISODE_RECORD,
    EPISODE_RECORD_FEATURE,
    EPISODES_DIR,
    INFO_PATH,
    LABELS_FEATURES,
    SCHEMAS,
    SCORE_COLUMNS,
    SCORED_FEATURES,
    SIDECAR_FORMAT_VERSION,
    SIDECAR_PATH,
    STATS_PATH,
)
from fabco_envs.pose_checks import MAX_SPEED
from fabco_envs.robot import robot_limits_from_file, wrap_angle
from fabco_envs.task_env import OBSERVATION_MARGIN
from fabco_envs.tasks import RENAMED_TASK_IDS, TASKS, current_task_id
from fabco_feasibility.scores import haptic_pwm, training_weights

KIND_NAMES = {
    "demonstrations": "demonstrations",
    "robot": "robot data",
    "scored": "scores",
    "labels": "training labels",
}
UNIT_INTERVAL_COLUMNS = ("feasibility", "feasibility.pose", "haptic.pwm")
BINARY_COLUMNS = ("weight",)
DEMO_EPISODE_KEYS = (
    "condition",
    "subject",
    "demonstration_index",
    "sigma_f",
    "kappa",
    "gamma",
    "tau",
    "dynamics",
)
"""Keys every demonstration episode's sidecar entry must have."""
SCORED_EPISODE_KEYS = ("sigma_f", "kappa", "gamma", "tau", "dynamics")
"""Keys every scored episode's sidecar entry must have (how its scores were computed)."""
ENTRY_KEYS = {"demonstrations": DEMO_EPISODE_KEYS, "scored": SCORED_EPISODE_KEYS}
"""Sidecar kind -> the keys of its episode entries, for the kinds with scores."""
TIMESTAMP_TOLERANCE_S = 1e-4
"""Allowed deviation of a timestamp step from 1/fps (s); LeRobot's default ``tolerance_s``."""
MIN_EPISODE_LENGTH = 2
MAX_PLAUSIBLE_SPEED = MAX_SPEED
"""Fastest plausible motion (m/s, rad/s) of a hand-held tool or the robot
(:data:`fabco_envs.pose_checks.MAX_SPEED`); a step or an action beyond it is a unit mistake
(mm, degrees) or corrupt data."""
TARGET_TOLERANCE = 1e-4
"""How far (m) ``observation.environment_state`` may lie from the task's target."""
REACH_TOLERANCE = 0.005
"""How far (m) robot data may lie past the reachable box (soft joint limits, contacts)."""
LABEL_TOLERANCE = 1e-5
"""Allowed float32 rounding of a stored label against the value recomputed from f_t."""
AGGREGATIONS = {"fabco": "min", "paper": "mean"}
"""Sidecar ``estimator`` -> how f_t aggregates ``feasibility.pose``."""


def validate_dataset(root: str | Path) -> list[str]:
    """Problems found in the FABCO dataset at ``root``; ``[]`` when it is well-formed. Each
    problem starts with the file (or folder) it is in and names the field."""
    root = Path(root)
    info, problems = _read_json(root / INFO_PATH, INFO_PATH)
    if not isinstance(info, dict):
        return problems or [f"{INFO_PATH}: must hold a JSON object"]
    if type_problems := _check_info_types(info):
        return problems + type_problems
    sidecar, sidecar_problems = _read_sidecar(root, info)
    problems += sidecar_problems
    problems += _check_stats(root)
    features = info["features"]
    kind = sidecar.get("kind") if isinstance(sidecar, dict) else None
    problems += _check_features(features, kind if kind in SCHEMAS else None)
    if any(k not in features for k in DEFAULT_COLUMNS):
        return problems  # without LeRobot's columns the data cannot be read in order
    table, files, data_problems = _read_data(root, features, SCHEMAS.get(kind, DEMO_FEATURES))
    problems += data_problems
    episodes: dict[int, int] | None = None
    if table is not None:
        problems += _check_values(table, files)
        episodes, episode_problems = _check_episodes(table, files, info)
        problems += episode_problems
        problems += _check_episode_meta(root, episodes)
        problems += _check_tasks(root, table, info)
    if isinstance(sidecar, dict):
        problems += _check_sidecar(sidecar, info, episodes)
        if table is not None and kind in SCHEMAS:
            problems += _check_consistency(table, files, sidecar, info)
    elif sidecar is not None:
        problems.append(f"{SIDECAR_PATH}: must hold a JSON object")
    return problems


def check_valid_dataset(root: str | Path) -> None:
    """Raise ``ValueError`` (one line: the count and the first problem) unless
    :func:`validate_dataset` finds ``root`` a valid FABCO dataset."""
    problems = validate_dataset(root)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise ValueError(
            f"{root} is not a valid FABCO dataset: {problems[0]}{more}; "
            f"`fabco-dataset validate {root}` lists every problem"
        )


def load_valid_episodes(
    root: str | Path, required: tuple[str, ...] = ("observation.state", "action")
) -> list[dict[str, np.ndarray]]:
    """:func:`~fabco_datasets.episodes.load_episodes` after the checks of ``fabco-dataset
    validate``: what every command that reads a dataset uses, so a corrupt file ends in the
    problem that names it, not in an error deep inside the reader. The ``required`` columns
    are named first (an unlabelled dataset gets the command that labels it)."""
    check_required_columns(root, required)
    check_valid_dataset(root)
    return load_episodes(root, required=required)


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_codebase_version(value: object) -> bool:
    """A ``vMAJOR.MINOR`` string of the major version this lerobot reads (it refuses older
    majors and is not written for newer ones)."""
    if not isinstance(value, str):
        return False
    try:
        return packaging.version.parse(value).major == CODEBASE_MAJOR
    except packaging.version.InvalidVersion:
        return False


CODEBASE_MAJOR = packaging.version.parse(CODEBASE_VERSION).major
INFO_TYPES = {
    "codebase_version": (
        f"a LeRobot v{CODEBASE_MAJOR}.x version string like {CODEBASE_VERSION!r}",
        _is_codebase_version,
    ),
    "fps": ("a number > 0 (frames per second)", lambda v: _is_number(v) and v > 0),
    "total_episodes": ("an integer >= 0", _is_count),
    "total_frames": ("an integer >= 0", _is_count),
    "total_tasks": ("an integer >= 0", _is_count),
    "features": ("an object keyed by feature name", lambda v: isinstance(v, dict)),
}
"""Fields of ``meta/info.json`` that the checks or ``LeRobotDataset`` read, with the type
LeRobot writes them as."""


def _check_info_types(info: dict) -> list[str]:
    """``meta/info.json`` fields of the wrong type (e.g. ``"fps": "20"``), each named, and
    anything else lerobot's own ``DatasetInfo`` refuses."""
    problems = [
        f"{INFO_PATH}: {key} {info.get(key)!r} must be {what}"
        for key, (what, ok) in INFO_TYPES.items()
        if not ok(info.get(key))
    ]
    if not problems:
        problems = _check_feature_specs(info["features"])
    if not problems:
        try:
            DatasetInfo.from_dict(copy.deepcopy(info))
        except (TypeError, ValueError, AttributeError) as err:
            problems.append(f"{INFO_PATH}: LeRobot cannot read it ({err})")
    return problems


def _check_stats(root: Path) -> list[str]:
    """``meta/stats.json`` may be absent (LeRobot loads without it), but not garbage."""
    if not (root / STATS_PATH).exists():
        return []
    stats, problems = _read_json(root / STATS_PATH, STATS_PATH)
    if problems or isinstance(stats, dict):
        return problems
    return [f"{STATS_PATH}: must hold a JSON object keyed by feature name"]


def _check_feature_specs(features: dict) -> list[str]:
    """Each feature of ``meta/info.json`` is an object with a dtype string and a shape."""
    return [
        f"{INFO_PATH}: features.{key} must be an object with a dtype (string) and a shape "
        f"(list of integers), got {spec!r}"
        for key, spec in features.items()
        if not (
            isinstance(spec, dict)
            and isinstance(spec.get("dtype"), str)
            and isinstance(spec.get("shape"), list | tuple)
            and all(_is_count(n) for n in spec["shape"])
        )
    ]


def _read_json(path: Path, what: str) -> tuple[object, list[str]]:
    """The parsed JSON at ``path`` (None if absent or invalid) and the problems found."""
    if not path.is_file():
        return None, [f"{what}: missing"]
    try:
        return json.loads(path.read_text()), []
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        return None, [f"{what}: not valid JSON ({err})"]


def _read_sidecar(root: Path, info: dict) -> tuple[object, list[str]]:
    """The sidecar (the file, else the one the ``fabco.episode`` records give) and the
    problems found, among them a file that disagrees with the records in the data."""
    path = root / SIDECAR_PATH
    where = f"{SIDECAR_PATH} (FABCO sidecar)"
    if EPISODE_RECORD in info["features"] and (
        problem := _column_spec_problem(info["features"][EPISODE_RECORD], EPISODE_RECORD_FEATURE)
    ):
        return _read_json(path, where)[0], [f"{INFO_PATH}: {EPISODE_RECORD}: {problem}"]
    try:
        records = read_records(root, info)
    except (ValueError, pa.ArrowException, OSError) as err:
        return _read_json(path, where)[0], [f"{DATA_DIR}/: {err}"]
    if records is None or path.is_file():
        sidecar, problems = _read_json(path, where)
        if records and isinstance(sidecar, dict) and not problems:
            problems = _records_disagree(sidecar, records)
        return sidecar, problems
    try:
        return sidecar_from_records(records), []
    except ValueError as err:
        return None, [f"{DATA_DIR}/: {err}"]


def _records_disagree(sidecar: dict, records: dict[int, dict]) -> list[str]:
    """The dataset fields (task, fps, kind, robot limits) on which the sidecar file says
    otherwise than the data's ``fabco.episode`` records. Entries are not compared: while the
    file is there it is what the toolkit reads, and the paths in it move with the folder
    (a study cell run on another machine), where the records keep the path they were
    written with."""

    def field(fields: dict, key: str) -> object:
        value = fields.get(key)
        return RENAMED_TASK_IDS.get(value, value) if key == "task" else value

    return [
        f"{SIDECAR_PATH}: {key} differs from the {EPISODE_RECORD} records in the data"
        for key in AGREED_FIELDS
        if any(field(r["dataset"], key) != field(sidecar, key) for r in records.values())
    ]


def _column_spec_problem(found: dict, spec: dict) -> str | None:
    """How an ``info.json`` feature differs from ``spec`` in dtype or shape, or None."""
    if found["dtype"] != spec["dtype"]:
        return f"dtype {found['dtype']}, expected {spec['dtype']}"
    if list(found["shape"]) != list(spec["shape"]):
        return f"shape {list(found['shape'])}, expected {list(spec['shape'])}"
    return None


def _check_features(features: dict, kind: str | None) -> list[str]:
    """Columns, dtypes, shapes and names in ``info.json`` against the schema of ``kind``."""
    problems = []
    missing_default = [k for k in DEFAULT_COLUMNS if k not in features]
    if missing_default:
        problems.append(f"{INFO_PATH}: missing LeRobot columns: {', '.join(missing_default)}")
    if kind is not None:
        missing = [k for k in SCHEMAS[kind] if k not in features]
        if missing:
            problems.append(
                f"{INFO_PATH}: features lack the columns of FABCO {KIND_NAMES[kind]}: "
                + ", ".join(missing)
            )
        labels = [k for k in SCORE_COLUMNS if k not in SCHEMAS[kind] and k in features]
        if labels:
            problems.append(
                f"{SIDECAR_PATH}: kind {kind!r}, but the dataset has demonstration columns: "
                + ", ".join(labels)
            )
    else:
        lacks = {
            KIND_NAMES[name]: [k for k in schema if k not in features]
            for name, schema in SCHEMAS.items()
        }
        if all(lacks.values()):
            problems.append(
                f"{INFO_PATH}: features match neither FABCO schema: "
                + "; ".join(f"{name} need {', '.join(m)}" for name, m in lacks.items())
            )
    # A scored dataset's other features are the source's own; robot data's are a subset of
    # the demonstrations' with the same specs.
    for key, spec in (SCORED_FEATURES if kind == "scored" else _SPECS).items():
        if key not in features:
            continue
        found = features[key]
        if found["dtype"] != spec["dtype"]:
            problems.append(f"{INFO_PATH}: {key}: dtype {found['dtype']}, expected {spec['dtype']}")
        if list(found["shape"]) != list(spec["shape"]):
            problems.append(
                f"{INFO_PATH}: {key}: shape {list(found['shape'])}, expected {list(spec['shape'])}"
            )
        if spec["names"] is not None and found.get("names") != spec["names"]:
            problems.append(
                f"{INFO_PATH}: {key}: names {found.get('names')}, expected {spec['names']}"
            )
    return problems


def _read_data(
    root: Path, features: dict, schema: dict
) -> tuple[pa.Table | None, np.ndarray, list[str]]:
    """The columns of ``schema`` and LeRobot's of every data file, concatenated, with the
    file of each row (names relative to ``root``), after checking each file's columns against
    ``info.json`` and their arrow types against the schema (LeRobot casts every file to
    ``info.json``'s features, and the toolkit's reader expects fixed-size lists)."""
    paths = sorted(root.glob(f"{DATA_DIR}/*/*.parquet"))
    if not paths:
        return None, np.array([], dtype=object), [f"{DATA_DIR}/: no parquet files"]
    checked = [k for k in (*schema, *DEFAULT_COLUMNS) if k in features]
    tables, files, problems = [], [], []
    for path in paths:
        rel = path.relative_to(root).as_posix()
        try:
            table = pq.read_table(path)
        except (pa.ArrowException, OSError) as err:
            problems.append(f"{rel}: unreadable parquet ({err})")
            continue
        absent = [c for c in features if c not in table.column_names]
        if absent:
            problems.append(
                f"{rel}: columns listed in {INFO_PATH} are missing: {', '.join(absent)}"
            )
        extra = [c for c in table.column_names if c not in features]
        if extra:
            problems.append(
                f"{rel}: columns not listed in {INFO_PATH}'s features: {', '.join(extra)} "
                "(LeRobotDataset cannot load the file)"
            )
        if absent or extra:
            continue
        column_problems = [
            f"{rel}: {key}: {problem}"
            for key in checked
            if (problem := _column_problem(table[key], _COLUMN_SPECS.get(key, features[key])))
        ]
        problems += column_problems
        if not column_problems:
            tables.append(table.select(checked).cast(arrow_schema(features, checked)))
            files.append(np.full(table.num_rows, rel, dtype=object))
    if problems:
        return None, np.array([], dtype=object), problems
    return pa.concat_tables(tables), np.concatenate(files), []


_SPECS = {**DEMO_FEATURES, **LABELS_FEATURES, **SCORED_FEATURES}
"""The schema of every FABCO column the checks read (``ROBOT_FEATURES`` is a subset)."""


_COLUMN_SPECS = {**DEFAULT_FEATURES, **_SPECS}


def _column_problem(column: pa.ChunkedArray, spec: dict) -> str | None:
    """Why one file's column does not hold ``spec`` (dtype and shape), or None."""
    if column.null_count:
        return f"{column.null_count} null value(s)"
    width = int(np.prod(spec["shape"]))
    dtype = pa.from_numpy_dtype(np.dtype(spec["dtype"]))
    found = column.type
    if pa.types.is_fixed_size_list(found):
        found_width, found_dtype = found.list_size, found.value_type
    elif pa.types.is_list(found):  # as merge_datasets writes them: fine if all of one width
        lengths = pc.list_value_length(column).to_numpy(zero_copy_only=False)
        if np.any(lengths != width):
            return (
                f"lists of varying length, expected {width} value(s) of {spec['dtype']} per frame"
            )
        found_width, found_dtype = width, found.value_type
    else:
        found_width, found_dtype = 1, found
    if found_dtype != dtype:
        return f"data dtype {found_dtype}, expected {spec['dtype']}"
    if found_width != width:
        return f"{found_width} value(s) per frame, expected {width}"
    return None


def _values(column: pa.ChunkedArray) -> np.ndarray:
    """Column values as (frames, width): a fixed-size list column or a scalar one (the types
    :func:`_column_problem` lets through)."""
    array = column.combine_chunks()
    if pa.types.is_fixed_size_list(array.type):
        flat = array.flatten().to_numpy(zero_copy_only=False)
        return flat.reshape(len(array), array.type.list_size)
    return array.to_numpy(zero_copy_only=False).reshape(-1, 1)


def _first_at(files: np.ndarray, episode: np.ndarray, frame: np.ndarray):
    """``where(bad)`` for masks over the rows: the file of the first bad row, and which
    frame it is (``unit``: what ``bad`` counts)."""

    def where(bad: np.ndarray, unit: str = "frame(s)") -> tuple[str, str]:
        first = int(np.flatnonzero(bad if bad.ndim == 1 else bad.any(axis=1))[0])
        at = f"episode {episode[first]}, frame {frame[first]}"
        return files[first], f"{int(bad.sum())} {unit}, first at {at}"

    return where


def _check_values(table: pa.Table, files: np.ndarray) -> list[str]:
    """Finiteness and ranges of the float columns (their types are checked per file)."""
    problems = []
    where = _first_at(files, table["episode_index"].to_numpy(), table["frame_index"].to_numpy())
    for key in table.column_names:
        values = _values(table[key])
        if not np.issubdtype(values.dtype, np.floating):
            continue
        checks = [("NaN or inf", ~np.isfinite(values))]
        if key in UNIT_INTERVAL_COLUMNS:
            checks.append(("outside [0, 1]", (values < 0.0) | (values > 1.0)))
        if key in BINARY_COLUMNS:
            checks.append(("not in {0, 1}", ~np.isin(values, (0.0, 1.0))))
        for what, bad in checks:
            if bad.any():
                file, at = where(bad, "value(s)")
                problems.append(f"{file}: {key}: {what}, {at}")
                break
    return problems


def _check_episodes(
    table: pa.Table, files: np.ndarray, info: dict
) -> tuple[dict[int, int], list[str]]:
    """Episode lengths, frame indices, timestamps and ``index``; returns ``{episode: length}``."""
    problems = []
    fps = info["fps"]
    episode = table["episode_index"].to_numpy()
    frame = table["frame_index"].to_numpy()
    timestamp = table["timestamp"].to_numpy().astype(np.float64)
    lengths: dict[int, int] = {}
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        lengths[int(e)] = len(rows)
        file = files[rows[0]]
        if len(rows) < MIN_EPISODE_LENGTH:
            problems.append(
                f"{file}: episode_index: episode {e} has {len(rows)} frame(s), at least "
                f"{MIN_EPISODE_LENGTH} needed"
            )
        if not np.array_equal(frame[rows], np.arange(len(rows))):
            problems.append(
                f"{file}: frame_index of episode {e} does not count 0, 1, …, {len(rows) - 1}"
            )
        steps = np.diff(timestamp[rows])
        if len(steps) and np.any(np.abs(steps - 1.0 / fps) > TIMESTAMP_TOLERANCE_S):
            problems.append(
                f"{file}: timestamp of episode {e} steps by {float(np.median(steps)):.6g} s, "
                f"inconsistent with fps {fps} (1/fps = {1.0 / fps:.6g} s)"
            )
    index = table["index"].to_numpy()
    counts = np.bincount(index[(index >= 0) & (index < len(index))], minlength=len(index))
    misplaced = (index < 0) | (index >= len(index))
    misplaced[~misplaced] = counts[index[~misplaced]] > 1
    if misplaced.any():
        file = files[np.flatnonzero(misplaced)[0]]
        problems.append(f"{file}: index does not count 0 … {table.num_rows - 1} over the data")
    if info["total_frames"] != table.num_rows:
        problems.append(
            f"{INFO_PATH}: total_frames {info['total_frames']}, the data has {table.num_rows}"
        )
    if info["total_episodes"] != len(lengths):
        problems.append(
            f"{INFO_PATH}: total_episodes {info['total_episodes']}, the data has {len(lengths)}"
        )
    elif sorted(lengths) != list(range(len(lengths))):
        file = files[np.flatnonzero(episode >= len(lengths))[0]]
        problems.append(
            f"{file}: episode_index must count 0 … {len(lengths) - 1} (LeRobot reads episodes "
            f"by index), the data has {', '.join(map(str, sorted(lengths)))}"
        )
    return lengths, problems


def _check_tasks(root: Path, table: pa.Table, info: dict) -> list[str]:
    """``meta/tasks.parquet`` exists (``LeRobotDataset`` cannot load without it), has a row
    for every ``task_index`` of the data and as many rows as ``total_tasks`` counts (LeRobot
    reads no tasks when it is 0)."""
    path = root / DEFAULT_TASKS_PATH
    if not path.is_file():
        return [f"{DEFAULT_TASKS_PATH}: missing (LeRobotDataset needs it to load the dataset)"]
    try:
        listed = pq.read_table(path, columns=["task_index"])["task_index"].to_pylist()
    except (pa.ArrowException, OSError, KeyError) as err:
        return [f"{DEFAULT_TASKS_PATH}: unreadable or without task_index ({err})"]
    problems = []
    if info["total_tasks"] != len(listed):
        problems.append(
            f"{INFO_PATH}: total_tasks {info['total_tasks']}, {DEFAULT_TASKS_PATH} has "
            f"{len(listed)}"
        )
    if unknown := sorted(set(table["task_index"].to_pylist()) - set(listed)):
        problems.append(f"{DEFAULT_TASKS_PATH}: task_index: no row for {unknown} of the data")
    return problems


def _check_episode_meta(root: Path, lengths: dict[int, int] | None) -> list[str]:
    """``meta/episodes/`` lists the data's episodes, once each, with the data's lengths."""
    paths = sorted(root.glob(f"{EPISODES_DIR}/*/*.parquet"))
    if not paths:
        return [f"{EPISODES_DIR}/: no parquet files"]
    listed: dict[int, tuple[str, int]] = {}
    problems = []
    for path in paths:
        rel = path.relative_to(root).as_posix()
        try:
            table = pq.read_table(path, columns=["episode_index", "length"])
        except (pa.ArrowException, OSError, KeyError) as err:
            problems.append(f"{rel}: unreadable or without episode_index and length ({err})")
            continue
        rows = zip(table["episode_index"].to_pylist(), table["length"].to_pylist(), strict=True)
        for e, length in rows:
            if e in listed:
                problems.append(f"{rel}: episode_index {e} is listed twice")
            listed[e] = (rel, length)
    if problems or lengths is None:
        return problems
    if extra := sorted(set(listed) - set(lengths)):
        problems.append(
            f"{listed[extra[0]][0]}: episode_index {', '.join(map(str, extra))} not in the data"
        )
    if missing := sorted(set(lengths) - set(listed)):
        problems.append(
            f"{EPISODES_DIR}/: episode_index: no row for episode(s) "
            f"{', '.join(map(str, missing))} of the data"
        )
    for e in sorted(set(listed) & set(lengths)):
        rel, length = listed[e]
        if length != lengths[e]:
            problems.append(f"{rel}: length of episode {e} is {length}, the data has {lengths[e]}")
    return problems


def _check_sidecar(sidecar: dict, info: dict, lengths: dict[int, int] | None) -> list[str]:
    where = SIDECAR_PATH
    problems = []
    if sidecar.get("format_version") != SIDECAR_FORMAT_VERSION:
        problems.append(
            f"{where}: format_version {sidecar.get('format_version')!r}, "
            f"expected {SIDECAR_FORMAT_VERSION}"
        )
    kind = sidecar.get("kind")
    if kind not in SCHEMAS:
        problems.append(f"{where}: kind {kind!r}, expected one of {sorted(SCHEMAS)}")
    if not isinstance(sidecar.get("task"), str) or not sidecar.get("task"):
        problems.append(f"{where}: task must be a non-empty string (the env id)")
    if sidecar.get("fps") != info.get("fps"):
        problems.append(f"{where}: fps {sidecar.get('fps')!r}, {INFO_PATH} says {info.get('fps')}")
    if "robot_limits" in sidecar:
        try:
            robot_limits_from_file(sidecar["robot_limits"])
        except ValueError as err:
            problems.append(f"{where}: {err}")
    episodes = sidecar.get("episodes")
    if not isinstance(episodes, dict):
        return [*problems, f"{where}: episodes must be an object keyed by episode index"]
    if lengths is not None:
        expected = {str(e) for e in lengths}
        if missing := sorted(expected - set(episodes), key=int):
            problems.append(
                f"{where}: episodes has no entry for dataset episode(s) {', '.join(missing)}"
            )
        if extra := sorted(set(episodes) - expected):
            problems.append(
                f"{where}: episodes has entries for episode(s) not in the dataset: "
                + ", ".join(extra)
            )
    if kind in ENTRY_KEYS:
        for key, entry in episodes.items():
            length = None if lengths is None or not key.isdigit() else lengths.get(int(key))
            entry_problems = _check_demo_entry(entry, length, ENTRY_KEYS[kind])
            problems += [f"{where}: episode {key}: {p}" for p in entry_problems]
    return problems


def recording_notes(root: str | Path) -> list[str]:
    """Facts about how a (valid) dataset was recorded that are not problems: demonstration
    episodes that end at the task's completion, recorded under the rule that cut a
    demonstration there rather than keep it whole (``docs/decisions/0001``; a completed
    episode whose sidecar entry has no ``success_frame``)."""
    try:
        sidecar = read_sidecar(root)
    except (FileNotFoundError, ValueError):
        return []
    if sidecar.get("kind") != "demonstrations":
        return []
    entries = sidecar.get("episodes")
    if not isinstance(entries, dict):
        return []
    cut = sorted(
        (k for k, e in entries.items()
         if isinstance(e, dict) and e.get("success") is True and "success_frame" not in e),
        key=lambda k: int(k) if k.isdigit() else -1,
    )  # fmt: skip
    if not cut:
        return []
    shown = ", ".join(cut[:10]) + (" ..." if len(cut) > 10 else "")
    return [
        f"{SIDECAR_PATH}: {len(cut)} of {len(entries)} episode(s) ({shown}) end at the task's "
        "completion: recorded before recordings kept the whole demonstration, so what the "
        "demonstrator did after that frame is not in the data"
    ]


def _check_demo_entry(
    entry: object, length: int | None = None, keys: tuple[str, ...] = DEMO_EPISODE_KEYS
) -> list[str]:
    """Problems of one episode's sidecar entry, which must hold ``keys``."""
    if not isinstance(entry, dict):
        return ["must be an object"]
    missing = [k for k in keys if k not in entry]
    if missing:
        return [f"missing {', '.join(missing)}"]
    problems = []
    if "success_frame" in entry:
        frame, success = entry["success_frame"], entry.get("success")
        if frame is None:
            if success is True:
                problems.append("success is true but success_frame is null")
        elif not (isinstance(frame, int) and not isinstance(frame, bool) and frame >= 0):
            problems.append(f"success_frame {frame!r} must be null or a frame index >= 0")
        elif length is not None and frame >= length:
            problems.append(f"success_frame {frame} is past the episode's {length} frames")
        elif success is not True:
            problems.append(f"success_frame {frame} is set but success is {success!r}")
    sigma_f = np.asarray(entry["sigma_f"], dtype=object)
    n_pose = DEMO_FEATURES["feasibility.pose"]["shape"][0]
    if sigma_f.shape not in ((), (n_pose,)) or not all(
        _is_number(s) and s > 0 for s in sigma_f.flat
    ):
        problems.append(
            f"sigma_f must be > 0, a scalar or {n_pose} values (one per pose component)"
        )
    for key in ("kappa", "tau"):
        value = entry[key]
        if not _is_number(value) or not 0.0 <= value <= 1.0:
            problems.append(f"{key} {value!r} must be in [0, 1]")
    gamma = entry["gamma"]
    if not (_is_number(gamma) and isinstance(gamma, int)) or gamma < 1:
        problems.append(f"gamma {gamma!r} must be an integer >= 1 (steps)")
    return problems


def _check_consistency(table: pa.Table, files: np.ndarray, sidecar: dict, info: dict) -> list[str]:
    """Does the data fit the task, the robot and the labelling parameters of the sidecar?"""
    task = sidecar.get("task")
    if not isinstance(task, str) or not task:
        return []  # reported by _check_sidecar
    task = current_task_id(task, stacklevel=4)
    if task not in TASKS:
        return [f"{SIDECAR_PATH}: task {task!r} is not a FABCO task ({', '.join(sorted(TASKS))})"]
    env = TASKS[task].env_class
    kind = sidecar.get("kind")
    if kind == "scored":
        # The source's rate, states and actions are its own; the scores must fit together.
        needed = (*SCORE_COLUMNS, "episode_index", "frame_index")
        if any(key not in table.column_names for key in needed):
            return []  # reported by _check_features
        columns = {key: _values(table[key]).astype(np.float64) for key in needed}
        if not all(np.all(np.isfinite(v)) for v in columns.values()):
            return []  # reported by _check_values
        episode = columns["episode_index"][:, 0].astype(int)
        where = _first_at(files, episode, columns["frame_index"][:, 0].astype(int))
        entries = sidecar.get("episodes")
        if not isinstance(entries, dict):
            return []  # reported by _check_sidecar
        return _check_labels(columns, episode, entries, where, SCORED_EPISODE_KEYS)
    problems = []
    rate = env.metadata["render_fps"]
    if info["fps"] != rate:
        problems.append(f"{INFO_PATH}: fps {info['fps']}, but {task} runs at {rate} Hz")
    columns = {}
    for key in (*DEMO_FEATURES, "episode_index", "frame_index"):
        if key in table.column_names:
            values = _values(table[key]).astype(np.float64)
            if not np.all(np.isfinite(values)):
                return problems  # reported by _check_values
            columns[key] = values
    episode = columns["episode_index"][:, 0].astype(int)
    where = _first_at(files, episode, columns["frame_index"][:, 0].astype(int))
    target = columns.get("observation.environment_state")
    if target is not None:
        off = np.abs(target - env.target).max(axis=1) > TARGET_TOLERANCE
        if off.any():
            found = ", ".join(f"{v:.3f}" for v in target[np.flatnonzero(off)[0]])
            file, at = where(off)
            problems.append(
                f"{file}: observation.environment_state ({found}) is not {task}'s target "
                f"({', '.join(f'{v:.3f}' for v in env.target)}) in {at}: the sidecar's "
                "task does not match the data"
            )
    state = columns.get("observation.state")
    if state is not None:
        problems += _check_states(state, episode, sidecar, env, info["fps"], where)
    action = columns.get("action")
    if action is not None:
        fast = _faster_than_plausible(action)
        if fast.any():
            file, at = where(fast)
            problems.append(
                f"{file}: action: twists faster than {MAX_PLAUSIBLE_SPEED[0]:g} m/s or "
                f"{MAX_PLAUSIBLE_SPEED[1]:g} rad/s in {at} (m/s, rad/s expected)"
            )
    if sidecar.get("kind") == "demonstrations" and isinstance(sidecar.get("episodes"), dict):
        problems += _check_labels(columns, episode, sidecar["episodes"], where)
    return problems


def _faster_than_plausible(twist: np.ndarray) -> np.ndarray:
    linear, angular = MAX_PLAUSIBLE_SPEED
    return (np.linalg.norm(twist[:, :3], axis=1) > linear) | (
        np.linalg.norm(twist[:, 3:], axis=1) > angular
    )


def _check_states(state, episode, sidecar, env, fps, where) -> list[str]:
    """Positions in the task's volume, angles in [-π, π], steps of a plausible speed."""
    problems = []
    if sidecar.get("kind") == "robot":
        try:
            limits = robot_limits_from_file(sidecar.get("robot_limits"))
        except ValueError:
            return []  # reported by _check_sidecar
        low, high = env.robot_volume(limits)
        low, high, volume = low - REACH_TOLERANCE, high + REACH_TOLERANCE, "reachable box"
    else:
        low = env.workspace_low - OBSERVATION_MARGIN
        high = env.workspace_high + OBSERVATION_MARGIN
        volume = f"observation volume (workspace ± {OBSERVATION_MARGIN:g} m)"
    outside = np.any((state[:, :3] < low) | (state[:, :3] > high), axis=1)
    if outside.any():
        biggest = float(np.abs(state[:, :3]).max())
        hint = " (positions in mm?)" if biggest > 10 else ""
        file, at = where(outside)
        problems.append(
            f"{file}: observation.state: positions outside {sidecar['task']}'s {volume} in "
            f"{at}{hint}; the sidecar's task or the units do not match the data"
        )
    angles = np.abs(state[:, 3:]).max(axis=1) > np.pi + 1e-6
    if angles.any():
        file, at = where(angles)
        problems.append(f"{file}: observation.state: angles outside [-π, π] in {at} (degrees?)")
    if len(state) > 1:
        same = episode[1:] == episode[:-1]
        step = np.diff(state, axis=0)
        step[:, 3:] = wrap_angle(step[:, 3:])
        fast = np.zeros(len(state), dtype=bool)
        fast[1:] = same & _faster_than_plausible(step * fps)
        if fast.any():
            file, at = where(fast)
            problems.append(
                f"{file}: observation.state: steps faster than {MAX_PLAUSIBLE_SPEED[0]:g} m/s or "
                f"{MAX_PLAUSIBLE_SPEED[1]:g} rad/s at {fps} Hz in {at}"
                " (mm, degrees or the wrong fps?)"
            )
    return problems


def _check_labels(columns, episode, entries, where, keys=DEMO_EPISODE_KEYS) -> list[str]:
    """f_t against f_{t,d} and the estimator; w_t against f_t, κ, γ; s_PWM against f_t, τ
    (entries holding ``keys``)."""
    needed = ("feasibility", "feasibility.pose", "weight", "haptic.pwm")
    if any(k not in columns for k in needed):
        return []
    f_t = columns["feasibility"][:, 0]
    f_td = columns["feasibility.pose"]
    labels = (f_t, f_td, columns["haptic.pwm"])
    if (
        any(np.any((v < 0) | (v > 1)) for v in labels)
        or not np.isin(columns["weight"], (0, 1)).all()
    ):
        return []  # reported by _check_values
    bad = {key: np.zeros(len(f_t), dtype=bool) for key in needed[:1] + needed[2:]}
    said: dict[str, str] = {}
    for key, entry in entries.items():
        if not key.isdigit() or _check_demo_entry(entry, keys=keys):
            continue  # reported by _check_sidecar
        rows = episode == int(key)
        if not rows.any():
            continue
        f = f_t[rows]
        estimator = entry.get("estimator")
        aggregation = AGGREGATIONS.get(estimator, entry.get("aggregation"))
        if aggregation not in ("min", "mean"):
            aggregation = None  # unnamed: either is accepted
        candidates = [
            f_td[rows].min(axis=1) if a == "min" else f_td[rows].mean(axis=1)
            for a in ((aggregation,) if aggregation else ("min", "mean"))
        ]
        kappa, gamma, tau = entry["kappa"], entry["gamma"], entry["tau"]
        near_kappa = np.abs(f - kappa) < LABEL_TOLERANCE
        near_tau = np.abs(1.0 - f - tau) < LABEL_TOLERANCE
        checks = {
            "feasibility": (
                np.min([np.abs(c - f) for c in candidates], axis=0) > LABEL_TOLERANCE,
                f"the {aggregation} of feasibility.pose"
                + (f" (estimator {estimator!r})" if estimator else "")
                if aggregation
                else "the min or the mean of feasibility.pose",
            ),
            "weight": (
                (np.abs(training_weights(f, kappa, gamma) - columns["weight"][rows, 0]) > 0.5)
                & ~near_kappa,
                f"what feasibility, kappa {kappa} and gamma {gamma} give",
            ),
            "haptic.pwm": (
                (np.abs(haptic_pwm(f, tau) - columns["haptic.pwm"][rows, 0]) > LABEL_TOLERANCE)
                & ~near_tau,
                f"what feasibility and tau {tau} give (0 if 1 - f_t < tau, else 1 - f_t)",
            ),
        }
        for name, (mismatch, text) in checks.items():
            bad[name][rows] = mismatch
            if mismatch.any():
                said.setdefault(name, text)  # the parameters of the first episode that disagrees
    problems = []
    for key, mask in bad.items():
        if mask.any():
            file, at = where(mask)
            problems.append(f"{file}: {key}: not {said[key]} in {at}")
    return problems


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
