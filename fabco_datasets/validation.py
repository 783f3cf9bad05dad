"""Checks that a folder holds a well-formed FABCO dataset (LeRobot v3.0 + sidecar).

``validate_dataset(root)`` reads ``meta/info.json``, the data parquet files (with pyarrow,
independently of lerobot's reader), ``meta/episodes/`` and the sidecar ``meta/fabco.json``, and
returns the problems it finds as human-readable strings; an empty list means the dataset is
fine. Checked:

- schema: the columns of ``DEMO_FEATURES`` (sidecar kind ``"demonstrations"``) or
  ``ROBOT_FEATURES`` (kind ``"robot"``) and LeRobot's default columns are present, with the
  schema's dtype, shape and names, in ``info.json`` and in the data files;
- values: no nulls, NaN or inf; ``feasibility``, ``feasibility.pose`` and ``haptic.pwm`` in
  [0, 1]; ``weight`` in {0, 1};
- episodes: at least 2 frames each, ``frame_index`` counting 0, 1, …, timestamps stepping by
  1/fps (within LeRobot's default tolerance), ``index`` counting 0 … N-1, totals and episode
  lengths matching ``info.json`` and ``meta/episodes/``;
- sidecar: present, ``format_version`` 1, a known ``kind`` that fits the columns (robot data
  have no demonstration columns), a ``task``, ``fps`` equal to ``info.json``'s, exactly one
  entry per dataset episode (keys are the episode indices as strings) and, for
  demonstrations, each entry's ``condition``, ``subject``, ``demonstration_index``,
  ``sigma_f`` (> 0, a scalar or one per pose component), ``kappa`` and ``tau`` (in [0, 1]),
  ``gamma`` (an integer ≥ 1) and ``dynamics``;
- consistency (see :func:`_check_consistency`): the task is a FABCO env id whose control rate
  is ``info.json``'s fps and whose target is ``observation.environment_state``; states lie in
  the task's observation volume (robot data: in the robot's reachable box) with angles in
  [-π, π] and steps no faster than a person or the robot moves; actions of plausible size;
  for demonstrations, ``feasibility`` is the aggregate (min for the ``fabco`` estimator, mean
  for ``paper``) of ``feasibility.pose``, and ``weight`` and ``haptic.pwm`` are what f_t, κ, γ
  and τ of the episode's sidecar entry give.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from fabco_datasets.schema import (
    DATA_DIR,
    DEFAULT_COLUMNS,
    DEFAULT_TASKS_PATH,
    DEMO_FEATURES,
    EPISODES_DIR,
    INFO_PATH,
    SCHEMAS,
    SIDECAR_FORMAT_VERSION,
    SIDECAR_PATH,
)
from fabco_envs.pose_checks import MAX_SPEED
from fabco_envs.robot import robot_limits_from_file, wrap_angle
from fabco_envs.task_env import OBSERVATION_MARGIN
from fabco_envs.tasks import TASKS, current_task_id
from fabco_feasibility.scores import haptic_pwm, training_weights

KIND_NAMES = {"demonstrations": "demonstrations", "robot": "robot data"}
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
    """Problems found in the FABCO dataset at ``root``; ``[]`` when it is well-formed."""
    root = Path(root)
    info, problems = _read_json(root / INFO_PATH, INFO_PATH)
    if not isinstance(info, dict):
        return problems or [f"{INFO_PATH}: must hold a JSON object"]
    if type_problems := _check_info_types(info):
        return problems + type_problems
    sidecar, sidecar_problems = _read_json(root / SIDECAR_PATH, f"{SIDECAR_PATH} (FABCO sidecar)")
    problems += sidecar_problems
    features = info.get("features", {})
    kind = sidecar.get("kind") if isinstance(sidecar, dict) else None
    problems += _check_features(features, kind if kind in SCHEMAS else None)
    columns = [k for k in (*DEMO_FEATURES, *DEFAULT_COLUMNS) if k in features]
    table, data_problems = _read_data(root, columns)
    problems += data_problems
    episodes: dict[int, int] | None = None
    if table is not None:
        problems += _check_values(table, features)
        episodes, episode_problems = _check_episodes(table, info)
        problems += episode_problems
        problems += _check_episode_meta(root, episodes)
        problems += _check_tasks(root, table)
    if isinstance(sidecar, dict):
        problems += _check_sidecar(sidecar, info, episodes)
        if table is not None and kind in SCHEMAS:
            problems += _check_consistency(table, sidecar, info)
    elif sidecar is not None:
        problems.append(f"{SIDECAR_PATH}: must hold a JSON object")
    return problems


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


INFO_TYPES = {
    "fps": ("a number > 0 (frames per second)", lambda v: _is_number(v) and v > 0),
    "total_episodes": ("an integer >= 0", _is_count),
    "total_frames": ("an integer >= 0", _is_count),
    "features": ("an object keyed by feature name", lambda v: isinstance(v, dict)),
}
"""Fields of ``meta/info.json`` every check reads, with the type LeRobot writes them as."""


def _check_info_types(info: dict) -> list[str]:
    """``meta/info.json`` fields of the wrong type (e.g. ``"fps": "20"``), each named."""
    return [
        f"{INFO_PATH}: {key} {info.get(key)!r} must be {what}"
        for key, (what, ok) in INFO_TYPES.items()
        if not ok(info.get(key))
    ]


def _read_json(path: Path, what: str) -> tuple[object, list[str]]:
    """The parsed JSON at ``path`` (None if absent or invalid) and the problems found."""
    if not path.is_file():
        return None, [f"{what}: missing"]
    try:
        return json.loads(path.read_text()), []
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        return None, [f"{what}: not valid JSON ({err})"]


def _check_features(features: dict, kind: str | None) -> list[str]:
    """Columns, dtypes, shapes and names in ``info.json`` against the schema of ``kind``."""
    problems = []
    missing_default = [k for k in DEFAULT_COLUMNS if k not in features]
    if missing_default:
        problems.append(f"{INFO_PATH}: missing LeRobot columns: {', '.join(missing_default)}")
    if kind is not None:
        missing = [k for k in SCHEMAS[kind] if k not in features]
        if missing:
            problems.append(f"missing columns for FABCO {KIND_NAMES[kind]}: {', '.join(missing)}")
        labels = [k for k in DEMO_FEATURES if k not in SCHEMAS[kind] and k in features]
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
                "features match neither FABCO schema: "
                + "; ".join(f"{name} need {', '.join(m)}" for name, m in lacks.items())
            )
    for key, spec in DEMO_FEATURES.items():  # ROBOT_FEATURES is a subset with the same specs
        if key not in features:
            continue
        found = features[key]
        if found.get("dtype") != spec["dtype"]:
            problems.append(
                f"{key}: dtype {found.get('dtype')} in {INFO_PATH}, expected {spec['dtype']}"
            )
        if list(found.get("shape") or []) != list(spec["shape"]):
            problems.append(
                f"{key}: shape {found.get('shape')} in {INFO_PATH}, expected {list(spec['shape'])}"
            )
        if spec["names"] is not None and found.get("names") != spec["names"]:
            problems.append(f"{key}: names {found.get('names')}, expected {spec['names']}")
    return problems


def _read_data(root: Path, columns: list[str]) -> tuple[pa.Table | None, list[str]]:
    files = sorted(root.glob(f"{DATA_DIR}/*/*.parquet"))
    if not files:
        return None, [f"{DATA_DIR}/: no parquet files"]
    tables, problems = [], []
    for path in files:
        rel = path.relative_to(root).as_posix()
        try:
            table = pq.read_table(path)
        except (pa.ArrowException, OSError) as err:
            problems.append(f"{rel}: unreadable parquet ({err})")
            continue
        absent = [c for c in columns if c not in table.column_names]
        if absent:
            problems.append(
                f"{rel}: columns listed in {INFO_PATH} are missing: {', '.join(absent)}"
            )
            continue
        tables.append(table.select(columns))
    if problems:
        return None, problems
    try:
        return pa.concat_tables(tables), []
    except pa.ArrowInvalid as err:
        return None, [f"{DATA_DIR}/: the parquet files have different schemas ({err})"]


def _values(column: pa.ChunkedArray) -> tuple[np.ndarray | None, pa.DataType, str | None]:
    """Column values as (frames, width), the element type, and a shape problem if any."""
    array = column.combine_chunks()
    if pa.types.is_list(array.type) or pa.types.is_fixed_size_list(array.type):
        widths = pc.unique(pc.list_value_length(array)).to_pylist()
        if len(widths) != 1:
            return None, array.type.value_type, f"rows have different lengths {sorted(widths)}"
        flat = array.flatten().to_numpy(zero_copy_only=False)
        return flat.reshape(len(array), widths[0]), array.type.value_type, None
    return array.to_numpy(zero_copy_only=False).reshape(-1, 1), array.type, None


def _check_values(table: pa.Table, features: dict) -> list[str]:
    """Per-column element dtype and width (against the schema), nulls, finiteness and ranges."""
    problems = []
    episode = table["episode_index"].to_numpy() if "episode_index" in table.column_names else None
    frame = table["frame_index"].to_numpy() if "frame_index" in table.column_names else None

    def where(bad: np.ndarray) -> str:
        count = int(bad.sum())
        first = int(np.flatnonzero(bad.any(axis=1))[0])
        at = (
            f"row {first}"
            if episode is None or frame is None
            else f"episode {episode[first]}, frame {frame[first]}"
        )
        return f"{count} value(s), first at {at}"

    for key in table.column_names:
        column = table[key]
        if column.null_count:
            problems.append(f"{key}: {column.null_count} null value(s) in the data")
            continue
        values, dtype, shape_problem = _values(column)
        if values is None:
            problems.append(f"{key}: {shape_problem}")
            continue
        expected = DEMO_FEATURES.get(key, features[key])  # the schema, not what info.json says
        if dtype != pa.from_numpy_dtype(np.dtype(expected["dtype"])):
            problems.append(f"{key}: data dtype {dtype}, expected {expected['dtype']}")
        width = int(np.prod(expected["shape"]))
        if values.shape[1] != width:
            problems.append(f"{key}: {values.shape[1]} value(s) per frame, expected {width}")
            continue
        if not np.issubdtype(values.dtype, np.floating):
            continue
        non_finite = ~np.isfinite(values)
        if non_finite.any():
            problems.append(f"{key}: NaN or inf, {where(non_finite)}")
            continue
        if key in UNIT_INTERVAL_COLUMNS:
            outside = (values < 0.0) | (values > 1.0)
            if outside.any():
                problems.append(f"{key}: outside [0, 1], {where(outside)}")
        if key in BINARY_COLUMNS:
            not_binary = ~np.isin(values, (0.0, 1.0))
            if not_binary.any():
                problems.append(f"{key}: not in {{0, 1}}, {where(not_binary)}")
    return problems


def _check_episodes(table: pa.Table, info: dict) -> tuple[dict[int, int] | None, list[str]]:
    """Episode lengths, frame indices and timestamps; returns ``{episode: length}``."""
    if any(c not in table.column_names for c in ("episode_index", "frame_index", "timestamp")):
        return None, []
    problems = []
    fps = info.get("fps")
    episode = table["episode_index"].to_numpy()
    frame = table["frame_index"].to_numpy()
    timestamp = table["timestamp"].to_numpy().astype(np.float64)
    lengths: dict[int, int] = {}
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        lengths[int(e)] = len(rows)
        if len(rows) < MIN_EPISODE_LENGTH:
            problems.append(
                f"episode {e}: {len(rows)} frame(s), at least {MIN_EPISODE_LENGTH} needed"
            )
        if not np.array_equal(frame[rows], np.arange(len(rows))):
            problems.append(f"episode {e}: frame_index does not count 0, 1, …, {len(rows) - 1}")
        steps = np.diff(timestamp[rows])
        if fps and len(steps) and np.any(np.abs(steps - 1.0 / fps) > TIMESTAMP_TOLERANCE_S):
            problems.append(
                f"episode {e}: timestamps step by {float(np.median(steps)):.6g} s, "
                f"inconsistent with fps {fps} (1/fps = {1.0 / fps:.6g} s)"
            )
    if "index" in table.column_names and not np.array_equal(
        np.sort(table["index"].to_numpy()), np.arange(table.num_rows)
    ):
        problems.append(f"index does not count 0 … {table.num_rows - 1}")
    if info.get("total_frames") != table.num_rows:
        problems.append(
            f"{INFO_PATH}: total_frames {info.get('total_frames')}, the data has {table.num_rows}"
        )
    if info.get("total_episodes") != len(lengths):
        problems.append(
            f"{INFO_PATH}: total_episodes {info.get('total_episodes')}, the data has {len(lengths)}"
        )
    elif sorted(lengths) != list(range(len(lengths))):
        problems.append(
            f"episode_index must count 0 … {len(lengths) - 1} (LeRobot reads episodes by "
            f"index), the data has {', '.join(map(str, sorted(lengths)))}"
        )
    return lengths, problems


def _check_tasks(root: Path, table: pa.Table) -> list[str]:
    """``meta/tasks.parquet`` exists (``LeRobotDataset`` cannot load without it) and has a
    row for every ``task_index`` of the data."""
    path = root / DEFAULT_TASKS_PATH
    if not path.is_file():
        return [f"{DEFAULT_TASKS_PATH}: missing (LeRobotDataset needs it to load the dataset)"]
    try:
        listed = set(pq.read_table(path, columns=["task_index"])["task_index"].to_pylist())
    except (pa.ArrowException, OSError, KeyError) as err:
        return [f"{DEFAULT_TASKS_PATH}: unreadable or without task_index ({err})"]
    if "task_index" in table.column_names:
        used = set(table["task_index"].to_pylist())
        if unknown := sorted(used - listed):
            return [f"{DEFAULT_TASKS_PATH}: no row for task_index {unknown} of the data"]
    return []


def _check_episode_meta(root: Path, lengths: dict[int, int] | None) -> list[str]:
    """``meta/episodes/`` lists the data's episodes with the data's lengths."""
    files = sorted(root.glob(f"{EPISODES_DIR}/*/*.parquet"))
    if not files:
        return [f"{EPISODES_DIR}/: no parquet files"]
    try:
        table = pa.concat_tables(
            pq.read_table(f, columns=["episode_index", "length"]) for f in files
        )
    except (pa.ArrowException, OSError, KeyError) as err:
        return [f"{EPISODES_DIR}/: unreadable ({err})"]
    listed = dict(zip(table["episode_index"].to_pylist(), table["length"].to_pylist(), strict=True))
    if lengths is not None and listed != lengths:
        differ = sorted(e for e in set(listed) | set(lengths) if listed.get(e) != lengths.get(e))
        return [
            f"{EPISODES_DIR}/: episodes {differ} disagree with the data (missing or other length)"
        ]
    return []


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
            problems.append(f"{where}: no entry for dataset episode(s) {', '.join(missing)}")
        if extra := sorted(set(episodes) - expected):
            problems.append(
                f"{where}: entries for episode(s) not in the dataset: {', '.join(extra)}"
            )
    if kind == "demonstrations":
        for key, entry in episodes.items():
            length = None if lengths is None or not key.isdigit() else lengths.get(int(key))
            problems += [f"{where}: episode {key}: {p}" for p in _check_demo_entry(entry, length)]
    return problems


def recording_notes(root: str | Path) -> list[str]:
    """Facts about how a (valid) dataset was recorded that are not problems: demonstration
    episodes that end at the task's completion, recorded under the rule that cut a
    demonstration there rather than keep it whole (``docs/decisions/0001``; a completed
    episode whose sidecar entry has no ``success_frame``)."""
    sidecar, _ = _read_json(Path(root) / SIDECAR_PATH, SIDECAR_PATH)
    if not isinstance(sidecar, dict) or sidecar.get("kind") != "demonstrations":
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


def _check_demo_entry(entry: object, length: int | None = None) -> list[str]:
    if not isinstance(entry, dict):
        return ["must be an object"]
    missing = [k for k in DEMO_EPISODE_KEYS if k not in entry]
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


def _check_consistency(table: pa.Table, sidecar: dict, info: dict) -> list[str]:
    """Does the data fit the task, the robot and the labelling parameters of the sidecar?"""
    task = sidecar.get("task")
    if not isinstance(task, str) or not task:
        return []  # reported by _check_sidecar
    task = current_task_id(task, stacklevel=4)
    if task not in TASKS:
        return [f"{SIDECAR_PATH}: task {task!r} is not a FABCO task ({', '.join(sorted(TASKS))})"]
    env = TASKS[task].env_class
    problems = []
    rate = env.metadata["render_fps"]
    if _is_number(info.get("fps")) and info["fps"] != rate:
        problems.append(f"{INFO_PATH}: fps {info['fps']}, but {task} runs at {rate} Hz")
    columns = {}
    for key in (*DEMO_FEATURES, "episode_index", "frame_index"):
        if key in table.column_names:
            values, _, _ = _values(table[key])
            width = int(np.prod(DEMO_FEATURES[key]["shape"])) if key in DEMO_FEATURES else 1
            if (
                values is None
                or values.shape[1] != width
                or not np.all(np.isfinite(values.astype(np.float64)))
            ):
                return problems  # reported by _check_values
            columns[key] = values.astype(np.float64)
    if "episode_index" not in columns or "frame_index" not in columns:
        return problems
    episode = columns["episode_index"][:, 0].astype(int)
    frame = columns["frame_index"][:, 0].astype(int)

    def where(bad: np.ndarray) -> str:
        first = int(np.flatnonzero(bad)[0])
        return f"{int(bad.sum())} frame(s), first at episode {episode[first]}, frame {frame[first]}"

    target = columns.get("observation.environment_state")
    if target is not None:
        off = np.abs(target - env.target).max(axis=1) > TARGET_TOLERANCE
        if off.any():
            found = ", ".join(f"{v:.3f}" for v in target[np.flatnonzero(off)[0]])
            problems.append(
                f"observation.environment_state ({found}) is not {task}'s target "
                f"({', '.join(f'{v:.3f}' for v in env.target)}) in {where(off)}: the sidecar's "
                "task does not match the data"
            )
    state = columns.get("observation.state")
    if state is not None:
        problems += _check_states(state, episode, sidecar, env, info.get("fps"), where)
    action = columns.get("action")
    if action is not None:
        fast = _faster_than_plausible(action)
        if fast.any():
            problems.append(
                f"action: twists faster than {MAX_PLAUSIBLE_SPEED[0]:g} m/s or "
                f"{MAX_PLAUSIBLE_SPEED[1]:g} rad/s in {where(fast)} (m/s, rad/s expected)"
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
        problems.append(
            f"observation.state: positions outside {sidecar['task']}'s {volume} in "
            f"{where(outside)}{hint}; the sidecar's task or the units do not match the data"
        )
    angles = np.abs(state[:, 3:]).max(axis=1) > np.pi + 1e-6
    if angles.any():
        problems.append(f"observation.state: angles outside [-π, π] in {where(angles)} (degrees?)")
    if _is_number(fps) and fps > 0 and len(state) > 1:
        same = episode[1:] == episode[:-1]
        step = np.diff(state, axis=0)
        step[:, 3:] = wrap_angle(step[:, 3:])
        fast = np.zeros(len(state), dtype=bool)
        fast[1:] = same & _faster_than_plausible(step * fps)
        if fast.any():
            problems.append(
                f"observation.state: steps faster than {MAX_PLAUSIBLE_SPEED[0]:g} m/s or "
                f"{MAX_PLAUSIBLE_SPEED[1]:g} rad/s at {fps} Hz in {where(fast)}"
                " (mm, degrees or the wrong fps?)"
            )
    return problems


def _check_labels(columns, episode, entries, where) -> list[str]:
    """f_t against f_{t,d} and the estimator; w_t against f_t, κ, γ; s_PWM against f_t, τ."""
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
        if not key.isdigit() or _check_demo_entry(entry):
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
    return [f"{key}: not {said[key]} in {where(mask)}" for key, mask in bad.items() if mask.any()]


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
