"""Load a ``fabco_chunking`` checkpoint of ``lerobot-train`` as a :class:`ChunkingPolicy`.

A LeRobot checkpoint folder (``.../pretrained_model``) holds ``config.json`` (LeRobot's config,
``"type": "fabco_chunking"``) and ``model.safetensors`` (the policy's state: the network and
its normalisation buffers under ``model.``). That is all a ``ChunkingPolicy`` needs, so
``eval.py`` rolls a ``lerobot-train`` checkpoint out with the same code as a ``train.py policy``
one, without importing LeRobot. Only ``model.safetensors`` is read, with strict key checking.
"""

from __future__ import annotations

import json
from pathlib import Path

from huggingface_hub import constants, snapshot_download
from safetensors.torch import load_file

from fabco_policies.policy import ChunkingPolicy

POLICY_TYPE = "fabco_chunking"
PREFIX = "model."
CHECKPOINT_FILES = ("config.json", "model.safetensors", "*.json", "*.safetensors", "README.md")


def lerobot_policy_type(config_file: str | Path) -> str | None:
    """The LeRobot policy ``type`` a ``config.json`` names (None for a FABCO-native config)."""
    config = json.loads(Path(config_file).read_text())
    return config.get("type") if "fabco_class" not in config else None


def load_lerobot_chunking_policy(
    path_or_repo_id: str | Path,
    *,
    expected_task: str | None = None,
    revision: str | None = None,
    endpoint: str | None = None,
) -> ChunkingPolicy:
    """A ``fabco_chunking`` checkpoint (folder, or Hub repo id) as a ``ChunkingPolicy``.

    Raises ``ValueError`` for another policy type or (with ``expected_task``) another task.
    """
    folder = Path(path_or_repo_id)
    if not folder.is_dir():
        folder = Path(
            snapshot_download(
                str(path_or_repo_id),
                revision=revision,
                endpoint=endpoint,
                allow_patterns=list(CHECKPOINT_FILES),
            )
        )
    config = json.loads((folder / constants.CONFIG_NAME).read_text())
    if config.get("type") != POLICY_TYPE:
        raise ValueError(
            f"{path_or_repo_id}: a LeRobot {config.get('type')!r} policy, not {POLICY_TYPE!r}"
        )
    from fabco_envs.tasks import current_task_id

    # ChunkingPolicy warns about an old id; the comparison only reads it as the new.
    saved_task = current_task_id(config.get("task"), warn=False)
    if expected_task is not None and saved_task != current_task_id(expected_task, warn=False):
        raise ValueError(
            f"{path_or_repo_id} was trained for task {config.get('task')!r}, not {expected_task!r}"
        )
    state = load_file(folder / constants.SAFETENSORS_SINGLE_FILE)
    policy = ChunkingPolicy(
        state_dim=config["input_features"]["observation.state"]["shape"][0],
        action_dim=config["output_features"]["action"]["shape"][0],
        k=config["chunk_size"],
        hidden=config["hidden"],
        newest_first=config["newest_first"],
        fps=config["fps"] or 20.0,
        task=config["task"],
        robot_limits=config["robot_limits"],
        history=config.get("history", 0),  # checkpoints from before the plugin had one
    )
    policy.load_state_dict({k.removeprefix(PREFIX): v for k, v in state.items()}, strict=True)
    policy.eval()
    policy.reset()
    return policy
