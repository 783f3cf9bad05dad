"""Checkpoints through ``huggingface_hub``'s ``PyTorchModelHubMixin``, never unpickling.

The mixin writes ``config.json`` (the constructor arguments), ``model.safetensors`` and a model
card ``README.md``. FABCO models add the key ``"fabco_class"`` (``CLASS_KEY``: the class name,
``"DynamicsModels"`` or ``"ChunkingPolicy"``) to ``config.json``, since the mixin records no
class, and refuse to load a config that names another class. The mixin's loader falls back to
a pickled ``pytorch_model.bin`` and loads non-strictly; FABCO models read ``model.safetensors``
only, with strict key checking, so loading a model from a Hub never runs code. For a Hub other
than the default endpoint, see :mod:`fabco_policies.hub_models`.
"""

from __future__ import annotations

import inspect
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import safetensors.torch
from huggingface_hub import PyTorchModelHubMixin, constants, hf_hub_download

CLASS_KEY = "fabco_class"
"""Key of ``config.json`` naming the class that saved the checkpoint."""


def check_class(config: dict, cls: type, source: str) -> None:
    """Raise ``ValueError`` when ``config`` (of ``config.json`` at ``source``) names a class
    other than ``cls``; a config without ``CLASS_KEY`` passes."""
    saved = config.get(CLASS_KEY)
    if saved is not None and saved != cls.__name__:
        raise ValueError(
            f"{source} holds a {saved} checkpoint ({CLASS_KEY} in {constants.CONFIG_NAME}), "
            f"not a {cls.__name__}"
        )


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
    reads them back (the constructor's signature is the one list of them).
    """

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
        :func:`fabco_policies.hub_models.push_model` for another)."""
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
        check_class(config or {}, cls, model_id)
        model = cls(**model_kwargs)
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
