"""Each episode's FABCO record, kept in the data so that LeRobot's own editing tools carry it.

LeRobot's ``dataset_tools`` (``delete_episodes``, ``split_dataset``, ``merge_datasets``,
``add_features``) build a new dataset from the data files, ``meta/info.json``'s features and
the LeRobot columns of ``meta/episodes``: the sidecar ``meta/fabco.json`` is not among them,
and extra ``meta/episodes`` columns are dropped. A data column is carried, re-indexed with
its episode. So every frame of a FABCO episode also holds, in the string column
``fabco.episode`` (:data:`~fabco_datasets.schema.EPISODE_RECORD`), the episode's record::

    {"dataset": {<the sidecar's fields but "episodes">}, "episode": {<its sidecar entry>}}

(compact JSON, keys sorted; parquet stores the repeated text once per file, dictionary-encoded).
A dataset whose sidecar file is gone has it re-derived from the records
(:func:`sidecar_from_records`): the episodes keyed by their new indices, and the dataset
fields on which every record agrees, which must include ``format_version``, ``kind``,
``task``, ``fps`` and ``robot_limits`` (a merge of datasets of different tasks or robots is
not one FABCO dataset).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as pa_ds

from fabco_datasets.schema import DATA_DIR, EPISODE_RECORD

AGREED_FIELDS = ("format_version", "kind", "task", "fps", "robot_limits")
"""Dataset fields every record of a dataset must share."""


def episode_record(dataset: dict, entry: dict) -> str:
    """The record text of one episode: ``dataset`` (sidecar fields, at least
    :data:`AGREED_FIELDS`) and ``entry`` (its per-episode sidecar entry)."""
    return json.dumps({"dataset": dataset, "episode": entry}, sort_keys=True, separators=(",", ":"))


def read_records(root: str | Path, info: dict) -> dict[int, dict] | None:
    """Each committed episode's record (decoded), by episode index; ``None`` when the dataset
    (``info``: its ``meta/info.json``) has no ``fabco.episode`` column.

    Raises ``ValueError`` naming the problem when a record is missing, is not a JSON object
    with ``dataset`` and ``episode`` objects, or differs between frames of one episode.
    """
    if EPISODE_RECORD not in info["features"]:
        return None
    root = Path(root)
    files = sorted(str(p) for p in root.glob(f"{DATA_DIR}/*/*.parquet"))
    total = int(info["total_episodes"])
    if not files or total == 0:
        return {}
    columns = ["episode_index", EPISODE_RECORD]
    schema = pa.schema([("episode_index", pa.int64()), (EPISODE_RECORD, pa.string())])
    table = pa_ds.dataset(files, format="parquet", schema=schema).to_table(
        columns=columns, filter=pa_ds.field("episode_index") < total
    )
    column = table[EPISODE_RECORD].combine_chunks()
    if column.null_count:
        raise ValueError(f"{EPISODE_RECORD}: {column.null_count} frame(s) without a record")
    encoded = column.dictionary_encode() if not pa.types.is_dictionary(column.type) else column
    texts = encoded.dictionary.to_pylist()
    pairs = np.unique(
        np.stack([table["episode_index"].to_numpy(), encoded.indices.to_numpy()]), axis=1
    )
    episodes, counts = np.unique(pairs[0], return_counts=True)
    if (counts > 1).any():
        raise ValueError(
            f"{EPISODE_RECORD}: the frames of episode {int(episodes[counts > 1][0])} hold "
            "different records"
        )
    records = {}
    for episode, text_index in pairs.T.tolist():
        try:
            record = json.loads(texts[text_index])
        except json.JSONDecodeError as err:
            raise ValueError(f"{EPISODE_RECORD}: episode {episode}: not JSON ({err})") from err
        if not (
            isinstance(record, dict)
            and isinstance(record.get("dataset"), dict)
            and isinstance(record.get("episode"), dict)
        ):
            raise ValueError(
                f"{EPISODE_RECORD}: episode {episode}: expected an object with 'dataset' and "
                "'episode' objects"
            )
        records[episode] = record
    return records


def sidecar_from_records(records: dict[int, dict]) -> dict:
    """The sidecar the records of a dataset give: the dataset fields all records share, and
    ``episodes`` keyed by episode index (strings, as in the file).

    Raises ``ValueError`` when there is no record, or when records disagree on a field of
    :data:`AGREED_FIELDS` (naming the field and the first two episodes that differ).
    """
    if not records:
        raise ValueError(f"{EPISODE_RECORD}: no episode holds a record")
    order = sorted(records)
    first = records[order[0]]["dataset"]
    shared = {}
    for key, value in first.items():
        if all(records[e]["dataset"].get(key, _ABSENT) == value for e in order):
            shared[key] = value
        elif key in AGREED_FIELDS:
            other = next(e for e in order if records[e]["dataset"].get(key, _ABSENT) != value)
            raise ValueError(
                f"{EPISODE_RECORD}: episodes {order[0]} and {other} come from datasets of "
                f"different {key} ({value!r} and {records[other]['dataset'].get(key)!r}), so "
                "they are not one FABCO dataset"
            )
    if missing := [key for key in AGREED_FIELDS if key not in shared]:
        raise ValueError(f"{EPISODE_RECORD}: the records lack {', '.join(missing)}")
    return {**shared, "episodes": {str(e): records[e]["episode"] for e in order}}


_ABSENT = object()
