"""Checkpoints through ``huggingface_hub``'s ``PyTorchModelHubMixin``, never unpickling.

The mixin writes ``config.json`` (the constructor arguments), ``model.safetensors`` and a model
card ``README.md``. FABCO models add the key ``"fabco_class"`` (``CLASS_KEY``: the class name,
``"DynamicsModels"`` or ``"ChunkingPolicy"``) to ``config.json``, since the mixin records no
class, and refuse to load a config that lacks the key, names another class or has keys the
class does not take (the mixin would silently ignore them). The mixin's loader falls back to
a pickled ``pytorch_model.bin`` and loads non-strictly; FABCO models read ``model.safetensors``
only, with strict key checking, so loading a model from a Hub never runs code. For a Hub other
than the default endpoint, see :mod:`fabco_hub.models`.
"""

from __future__ import annotations

import inspect
import json
import os
from pathlib import Path
from typing import Any, Self

import numpy as np
import safetensors.torch
from huggingface_hub import PyTorchModelHubMixin, constants, hf_hub_download

from fabco_envs.tasks import TaskSpec

CLASS_KEY = "fabco_class"
"""Key of ``config.json`` naming the class that saved the checkpoint."""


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
    unknown = sorted(set(config) - known - {CLASS_KEY})
    if unknown:
        raise ValueError(
            f"{source}: {constants.CONFIG_NAME} has key(s) {unknown} that {cls.__name__} does "
            f"not take (known: {sorted(known)})"
        )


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
        """As the mixin's; ``config.json`` also gets ``CLASS_KEY``, after any rewrite of it by a
        subclass's ``_save_pretrained``. ``push_to_hub`` uses the default endpoint (see
        :func:`fabco_hub.models.push_model` for another)."""
        save_directory = Path(save_directory)
        super().save_pretrained(save_directory, config=config, model_card_kwargs=model_card_kwargs)
        path = save_directory / constants.CONFIG_NAME
        saved = json.loads(path.read_text()) if path.is_file() else {}
        path.write_text(json.dumps({**saved, CLASS_KEY: type(self).__name__}, indent=2))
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
        safetensors.torch.load_model(model, model_file, strict=strict, device=map_location)
        model.eval()
        return model
