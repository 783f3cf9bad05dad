"""FABCO models (``DynamicsModels``, ``ChunkingPolicy``) on the Hugging Face Hub, or any Hub.

A model repo holds what ``save_pretrained`` writes: ``config.json`` (constructor arguments plus
``"fabco_class"``, see :mod:`fabco_hub.checkpoint`), ``model.safetensors`` and the model
card ``README.md``. :func:`load_model` downloads those three files only (``MODEL_FILES``), and
``config.json`` first: a config that names another class or task is refused before any weights
are fetched, and nothing executable (``*.py``, pickles such as ``pytorch_model.bin``) is ever
downloaded or loaded.

Both functions take ``endpoint``: the mixin's own ``push_to_hub`` and ``from_pretrained`` build
their Hub clients without one (they talk to ``HF_ENDPOINT`` as read when ``huggingface_hub``
was imported), so a self-hosted Hub or a test server is reached through these instead. Every
request has connect and read timeouts (``timeout``) and transient failures are retried
(:mod:`fabco_hub.http`), so an unresponsive Hub ends in a one-line
``HubUnavailableError`` naming the endpoint.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from huggingface_hub import HfApi, constants, hf_hub_download
from huggingface_hub.utils import validate_repo_id

from fabco_hub.checkpoint import SafetensorsModelMixin, check_config
from fabco_hub.http import (
    DEFAULT_MAX_ATTEMPTS,
    HubTimeouts,
    bounded,
    retry,
    retrying_snapshot,
    validate_revision,
)

CARD_NAME = "README.md"
MODEL_FILES = (constants.CONFIG_NAME, constants.SAFETENSORS_SINGLE_FILE, CARD_NAME)
"""The only files :func:`load_model` downloads."""


def load_model[M: SafetensorsModelMixin](
    cls: type[M],
    path_or_repo_id: str | Path,
    *,
    revision: str | None = None,
    endpoint: str | None = None,
    expected_task: str | None = None,
    token: str | bool | None = None,
    cache_dir: str | Path | None = None,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: HubTimeouts | float | None = None,
) -> M:
    """Load a ``cls`` model (in eval mode) from a local folder or a Hub repo ``user/name``.

    An existing directory is read as it is. A ``Path``, or a string that can only be a local
    path (absolute, ``./``/``../``/``~``, a backslash, more than one ``/``, or one whose
    parent folder exists here, like ``outputs/pol`` where ``outputs/`` exists) and no
    ``revision``, that is not a folder raises ``FileNotFoundError`` before any Hub lookup.
    Anything else must be a valid repo id (and
    ``revision`` a valid branch, tag or sha; default ``main``), checked before any network
    call. From a repo, ``config.json`` is downloaded first and checked, then
    ``model.safetensors`` and ``README.md`` at the same commit (through the huggingface_hub
    cache ``cache_dir``, default ``HF_HOME``'s). Raises ``ValueError`` when the config does not
    name ``cls`` (``"fabco_class"``) or, with ``expected_task``, names another task (a Gymnasium
    env id), ``FileNotFoundError`` when there is no ``model.safetensors``, and
    ``HubUnavailableError`` when the Hub does not answer (``timeout``: s per request, default
    10 s connect / 60 s read) in ``max_attempts`` tries.
    """
    source = str(path_or_repo_id)
    folder = Path(source)
    if not folder.is_dir() and (
        isinstance(path_or_repo_id, Path) or (revision is None and _names_a_local_path(source))
    ):
        raise FileNotFoundError(
            f"{source}: no such folder (it names a local path, so no Hub repo was tried; "
            "a Hub repo id is user/name)"
        )
    if folder.is_dir():
        if revision is not None:
            raise ValueError(f"{source} is a local folder: a revision applies to Hub repos only")
        _check_config(folder / constants.CONFIG_NAME, cls, source, expected_task)
    else:
        validate_repo_id(source)
        if revision is not None:
            validate_revision(revision)
        where = source if revision is None else f"{source}@{revision}"
        timeouts = HubTimeouts.of(timeout)
        with bounded(timeouts):
            config_file = Path(
                retry(
                    lambda: hf_hub_download(
                        source,
                        constants.CONFIG_NAME,
                        revision=revision,
                        endpoint=endpoint,
                        token=token,
                        cache_dir=cache_dir,
                        etag_timeout=timeouts.read,
                    ),
                    f"download {constants.CONFIG_NAME} of model repo {where}",
                    endpoint=endpoint,
                    timeouts=timeouts,
                    max_attempts=max_attempts,
                )
            )
            _check_config(config_file, cls, where, expected_task)
            commit = config_file.parent.name  # the cache's snapshots/<commit sha>/config.json
            folder = Path(
                retrying_snapshot(
                    source,
                    f"download model repo {where}",
                    endpoint=endpoint,
                    timeouts=timeouts,
                    max_attempts=max_attempts,
                    revision=commit,
                    token=token,
                    cache_dir=cache_dir,
                    allow_patterns=list(MODEL_FILES),
                )
            )
    if not (folder / constants.SAFETENSORS_SINGLE_FILE).is_file():
        raise FileNotFoundError(
            f"{source}: no {constants.SAFETENSORS_SINGLE_FILE} (pickled weights such as "
            f"{constants.PYTORCH_WEIGHTS_NAME} are never loaded)"
        )
    return cls.from_pretrained(folder)


def _names_a_local_path(source: str) -> bool:
    """Whether ``source`` can only mean a local path (see :func:`load_model`)."""
    if source.startswith(("/", "./", "../", "~")) or "\\" in source or source.endswith("/"):
        return True
    parts = source.split("/")
    return len(parts) != 2 or Path(parts[0]).is_dir()


def push_model(
    model: SafetensorsModelMixin,
    repo_id: str,
    *,
    endpoint: str | None = None,
    private: bool = False,
    token: str | bool | None = None,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    timeout: HubTimeouts | float | None = None,
) -> str:
    """Push ``model`` to the model repo ``repo_id`` at ``endpoint``; returns the commit sha.

    The repo is created if needed (``private`` applies only then); branch ``main`` becomes
    exactly what ``save_pretrained`` writes (``MODEL_FILES``; other remote files but
    ``.gitattributes`` are deleted), in one commit. Raises ``ValueError`` for an invalid
    ``repo_id`` before any network call, ``HubUnavailableError`` when the Hub does not answer
    (``timeout`` per request) in ``max_attempts`` tries (the commit is atomic: the remote then
    keeps its previous commit).
    """
    validate_repo_id(repo_id)
    if not isinstance(model, SafetensorsModelMixin):
        raise TypeError(f"expected a FABCO model, got {type(model).__name__}")
    timeouts = HubTimeouts.of(timeout)
    api = HfApi(endpoint=endpoint, token=token)
    with bounded(timeouts), tempfile.TemporaryDirectory(prefix="fabco-model-") as tmp:
        retry(
            lambda: api.create_repo(repo_id, private=private, exist_ok=True),
            f"create the model repo {repo_id}",
            endpoint=endpoint,
            timeouts=timeouts,
            max_attempts=max_attempts,
            consequence="nothing was pushed",
        )
        model.save_pretrained(tmp)
        commit = retry(
            lambda: api.upload_folder(
                repo_id=repo_id,
                folder_path=tmp,
                commit_message=f"Upload {type(model).__name__}",
                delete_patterns="*",
            ),
            f"commit to model repo {repo_id}",
            endpoint=endpoint,
            timeouts=timeouts,
            max_attempts=max_attempts,
            consequence="Hub commits are atomic, so the remote keeps its previous commit",
        )
    return commit.oid


def _check_config(path: Path, cls: type, source: str, expected_task: str | None) -> None:
    """Refuse (``ValueError``) a ``config.json`` that is not of a FABCO ``cls`` for the task."""
    if not path.is_file():
        raise FileNotFoundError(f"{source}: no {constants.CONFIG_NAME}")
    try:
        config = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{source}: {constants.CONFIG_NAME} is not valid JSON ({err})") from err
    check_config(config, cls, source)
    # A class may refuse a saved config on its own terms before its weights are fetched
    # (DynamicsModels: models of another robot).
    if (check_saved := getattr(cls, "check_saved_config", None)) is not None:
        check_saved(config, source)
    from fabco_envs.tasks import current_task_id

    # The model's constructor warns about an old id; the comparison only reads it as the new.
    saved_task = current_task_id(config.get("task"), warn=False)
    if expected_task is not None and saved_task != current_task_id(expected_task, warn=False):
        raise ValueError(
            f"{source} is a {cls.__name__} for task {config.get('task')!r}, not {expected_task!r}"
        )
