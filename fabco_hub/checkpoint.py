"""Checkpoints through ``huggingface_hub``'s ``PyTorchModelHubMixin``, never unpickling.

The mixin writes ``config.json`` (the constructor arguments), ``model.safetensors`` and a model
card ``README.md``. FABCO models add the key ``"fabco_class"`` (``CLASS_KEY``: the class name,
``"DynamicsModels"`` or ``"ChunkingPolicy"``) to ``config.json``, since the mixin records no
class, and refuse to load a config that lacks the key, names another class or has keys the
class does not take (the mixin would silently ignore them). The mixin's loader falls back to
a pickled ``pytorch_model.bin`` and loads non-strictly; FABCO models read ``model.safetensors``
only, with strict key checking, so loading a model from a Hub never runs code. For a Hub other
than the default endpoint, see :mod:`fabco_hub.models`.

``save_pretrained`` also records the sha256 of ``model.safetensors`` in ``config.json``
(``HASH_KEY``) and loading verifies it, so a weight file damaged on disk, in a cache or in
transit is refused by name: safetensors checks only its header, and a flipped bit among the
tensor data would otherwise load as a silently different model. Models saved before the key
existed load unverified, with a one-line note.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import os
from pathlib import Path
from typing import Any, Self

import numpy as np
import safetensors.torch
from huggingface_hub import PyTorchModelHubMixin, constants, hf_hub_download

from fabco_envs.tasks import TaskSpec

logger = logging.getLogger(__name__)

CLASS_KEY = "fabco_class"
"""Key of ``config.json`` naming the class that saved the checkpoint."""
HASH_KEY = "fabco_sha256"
"""Key of ``config.json`` mapping each weight file to its sha256 (hex) at save time."""


def check_config(config: object, cls: type, source: str) -> None:
    """Raise ``ValueError`` unless ``config`` (of ``config.json`` at ``source``) is a FABCO
    config of ``cls``: a dict naming ``cls`` under ``CLASS_KEY`` whose other keys are all
    constructor arguments of ``cls``."""
    if not isinstance(config, dict) or CLASS_KEY not in config:
        raise ValueError(
            f"{source} is not a FABCO checkpoint: its {constants.CONFIG_NAME} has no {CLASS_KEY!r}"
            f' (if you trust it, add "{CLASS_KEY}": "{cls.__name__}" to it)'
        )
    saved = config[CLASS_KEY]
    if saved != cls.__name__:
        raise ValueError(
            f"{source} holds a {saved} checkpoint ({CLASS_KEY} in {constants.CONFIG_NAME}), "
            f"not a {cls.__name__}"
        )
    known = set(inspect.signature(cls.__init__).parameters) - {"self"}
    unknown = sorted(set(config) - known - {CLASS_KEY, HASH_KEY})
    if unknown:
        raise ValueError(
            f"{source}: {constants.CONFIG_NAME} has key(s) {unknown} that {cls.__name__} does "
            f"not take (known: {sorted(known)})"
        )


MAX_WIDTH = 4096
"""Largest hidden width (``hidden``, ``idm_hidden``, ``fdm_hidden``) a model config may ask
for: 16 times the largest default (256), about 70 M weights in the five-layer networks, far
more than 6-D poses need; a larger value is a typo or a damaged file, and would otherwise
fail only in the allocator."""
MAX_STEPS = 600
"""Largest chunk length ``k`` and look-back (``history``, ``idm_past``), in control steps:
the longest episode of any FABCO task (circle tracing, 30 s at 20 Hz), past which a chunk or
a look-back can never be used."""


def check_size(name: str, value: object, maximum: int, minimum: int = 1) -> int:
    """``value`` after checking it is an integer in ``[minimum, maximum]``; else ``ValueError``
    naming ``name``, the value and the bounds."""
    if not isinstance(value, int) or isinstance(value, bool) or not minimum <= value <= maximum:
        raise ValueError(f"{name} must be an integer in [{minimum}, {maximum}], got {value!r}")
    return value


def check_task_rate(spec: TaskSpec | None, fps: object) -> float:
    """``fps`` as a float after checking it is the control rate of the task's env (Hz).

    Raises ``ValueError`` for an ``fps`` other than the task's (the envs run at one fixed rate;
    a model for another rate would be fed steps of the wrong length). With ``spec=None`` any
    finite ``fps > 0`` passes.
    """
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps < float("inf"):
        raise ValueError(f"fps must be a finite number > 0 (Hz), got {fps!r}")
    if spec is None:
        return float(fps)
    rate = spec.fps
    if abs(float(fps) - rate) > 1e-9:
        raise ValueError(f"fps={fps!r}, but {spec.env_id} runs at {rate:g} Hz")
    return float(fps)


def _task_id(value: Any) -> Any:
    """``value``, or its env id if it is a task spec."""
    return value.env_id if isinstance(value, TaskSpec) else value


def _plain(value: Any) -> Any:
    """A constructor argument as JSON: arrays and tuples as lists, objects with ``to_dict``
    (robot limits) as that dict."""
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


class SafetensorsModelMixin(PyTorchModelHubMixin):
    """``PyTorchModelHubMixin`` that tags ``config.json`` with the class name and whose
    ``from_pretrained`` checks that tag and reads ``model.safetensors`` only.

    A model keeps each constructor argument as the attribute of the same name; ``config``
    reads them back (the constructor's signature is the one list of them). A task may be
    passed as its :class:`fabco_envs.tasks.TaskSpec`; it is kept as its env id.
    """

    def __new__(cls, *args: Any, **kwargs: Any) -> Self:
        # The mixin records the constructor's arguments here (as JSON, a dataclass as a dict):
        # a task spec is recorded as its id, as if the id had been passed; __init__ still
        # gets the spec.
        return super().__new__(
            cls, *map(_task_id, args), **{k: _task_id(v) for k, v in kwargs.items()}
        )

    @property
    def config(self) -> dict[str, Any]:
        """The constructor arguments as plain JSON (what ``config.json`` holds): the current
        value of the attribute named after each parameter of ``__init__``."""
        names = list(inspect.signature(type(self).__init__).parameters)[1:]
        return {name: _plain(getattr(self, name)) for name in names}

    def save_pretrained(
        self,
        save_directory: str | Path,
        *,
        config: dict | None = None,
        repo_id: str | None = None,
        push_to_hub: bool = False,
        model_card_kwargs: dict[str, Any] | None = None,
        **push_to_hub_kwargs: Any,
    ) -> str | None:
        """As the mixin's; ``config.json`` also gets ``CLASS_KEY`` and ``HASH_KEY``, after any
        rewrite of it by a subclass's ``_save_pretrained``. ``push_to_hub`` uses the default
        endpoint (see :func:`fabco_hub.models.push_model` for another)."""
        save_directory = Path(save_directory)
        super().save_pretrained(save_directory, config=config, model_card_kwargs=model_card_kwargs)
        path = save_directory / constants.CONFIG_NAME
        saved = json.loads(path.read_text()) if path.is_file() else {}
        weights = constants.SAFETENSORS_SINGLE_FILE
        tags = {
            CLASS_KEY: type(self).__name__,
            HASH_KEY: {weights: file_sha256(save_directory / weights)},
        }
        path.write_text(json.dumps({**saved, **tags}, indent=2))
        if not push_to_hub:
            return None
        return self.push_to_hub(
            repo_id or save_directory.name,
            config=config,
            model_card_kwargs=model_card_kwargs,
            **push_to_hub_kwargs,
        )

    @classmethod
    def _from_pretrained(
        cls,
        *,
        model_id: str,
        revision: str | None,
        cache_dir: str | os.PathLike | None,
        force_download: bool,
        local_files_only: bool,
        token: str | bool | None,
        config: dict | None = None,
        map_location: str = "cpu",
        strict: bool = True,
        **model_kwargs: Any,
    ) -> Any:
        check_config(config, cls, model_id)
        try:
            model = cls(**model_kwargs)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{model_id}: invalid {constants.CONFIG_NAME}: {err}") from err
        if os.path.isdir(model_id):
            model_file = os.path.join(model_id, constants.SAFETENSORS_SINGLE_FILE)
        else:
            model_file = hf_hub_download(
                repo_id=model_id,
                filename=constants.SAFETENSORS_SINGLE_FILE,
                revision=revision,
                cache_dir=cache_dir,
                force_download=force_download,
                token=token,
                local_files_only=local_files_only,
            )
        check_weights(config, model_file, model_id)
        safetensors.torch.load_model(model, model_file, strict=strict, device=map_location)
        model.eval()
        return model


def file_sha256(path: str | os.PathLike) -> str:
    """The sha256 (hex) of the file at ``path``."""
    with open(path, "rb") as file:
        return hashlib.file_digest(file, "sha256").hexdigest()


def check_weights(config: dict, model_file: str | os.PathLike, source: str) -> None:
    """Raise ``ValueError`` unless ``model_file`` has the sha256 that ``config`` records for it
    (``HASH_KEY``); a config without the key (saved before it existed) passes with a note."""
    name = os.path.basename(model_file)
    recorded = config.get(HASH_KEY)
    if recorded is None:
        logger.warning(
            "%s: %s records no sha256 of %s (saved by an older version); loaded unverified",
            source,
            constants.CONFIG_NAME,
            name,
        )
        return
    expected = recorded.get(name) if isinstance(recorded, dict) else None
    if not isinstance(expected, str):
        raise ValueError(
            f"{source}: {HASH_KEY} in {constants.CONFIG_NAME} must map {name} to its sha256, "
            f"got {recorded!r}"
        )
    actual = file_sha256(model_file)
    if actual != expected:
        raise ValueError(
            f"{source}: {name} does not match the sha256 recorded in {constants.CONFIG_NAME} "
            f"({actual[:12]}… instead of {expected[:12]}…): the file is damaged or was changed "
            "after saving; not loaded"
        )
