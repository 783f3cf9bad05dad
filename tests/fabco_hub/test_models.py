"""FABCO models on a Hub: push_model / load_model against the local Hub server, real client."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from huggingface_hub import HfApi

from fabco_dynamics.models import DynamicsModels
from fabco_envs import CIRCLE_TRACING_ID, PEG_INSERTION_ID
from fabco_hub.checkpoint import CLASS_KEY, HASH_KEY, file_sha256
from fabco_hub.models import MODEL_FILES, load_model, push_model
from fabco_policies.policy import ChunkingPolicy

from support.hub_server import HubServer, hub_server_fixture  # noqa: F401
from support.models import (
    downloaded,
    make_dynamics,
    make_policy,
)

REPO = "fabco/peg-model"


MAKERS = {"dynamics": make_dynamics, "policy": make_policy}


def outputs(model: DynamicsModels | ChunkingPolicy) -> list[np.ndarray]:
    """What the model computes on fixed inputs: feasibility and actions, or action chunks."""
    rng = np.random.default_rng(42)
    if isinstance(model, DynamicsModels):
        poses = np.cumsum(rng.normal(0, 0.005, (30, 6)), axis=0) + [0, 0, 0.1, 0, 0, 0]
        result = model.feasibility(poses)
        return [result.f_t, result.f_td, result.actions]
    return [model.predict_chunk(rng.normal(size=(10, 6)))]


@pytest.fixture
def cache_dir(tmp_path: Path) -> Path:
    """The hub cache under the fixture's ``HF_HOME`` (in-process calls must pass it)."""
    return tmp_path / "hf_home" / "hub"


@pytest.mark.parametrize("kind", ["dynamics", "policy"])
def test_push_then_load_gives_the_same_model(
    hub_server: HubServer, cache_dir: Path, kind: str
) -> None:
    model = MAKERS[kind]()

    sha = push_model(model, REPO, endpoint=hub_server.url)
    loaded = load_model(
        type(model),
        REPO,
        endpoint=hub_server.url,
        expected_task=PEG_INSERTION_ID,
        cache_dir=cache_dir,
    )

    assert hub_server.head("model", REPO) == sha
    remote = hub_server.snapshot_bytes("model", REPO)
    assert set(remote) == {*MODEL_FILES, ".gitattributes"}
    assert json.loads(remote["config.json"])[CLASS_KEY] == type(model).__name__
    assert downloaded(hub_server) == set(MODEL_FILES)
    assert loaded.config == model.config
    assert not loaded.training
    state, loaded_state = model.state_dict(), loaded.state_dict()
    assert state.keys() == loaded_state.keys()
    assert all(torch.equal(state[k], loaded_state[k]) for k in state)
    for a, b in zip(outputs(model), outputs(loaded), strict=True):
        np.testing.assert_array_equal(a, b)


def test_load_by_revision(hub_server: HubServer, cache_dir: Path) -> None:
    first = push_model(make_policy(0), REPO, endpoint=hub_server.url)
    push_model(make_policy(1), REPO, endpoint=hub_server.url)

    old = load_model(
        ChunkingPolicy, REPO, revision=first, endpoint=hub_server.url, cache_dir=cache_dir
    )
    new = load_model(ChunkingPolicy, REPO, endpoint=hub_server.url, cache_dir=cache_dir)

    np.testing.assert_array_equal(outputs(old)[0], outputs(make_policy(0))[0])
    np.testing.assert_array_equal(outputs(new)[0], outputs(make_policy(1))[0])


def test_a_model_of_another_class_is_refused_before_its_weights(
    hub_server: HubServer, cache_dir: Path
) -> None:
    push_model(make_policy(), REPO, endpoint=hub_server.url)

    with pytest.raises(ValueError, match="holds a ChunkingPolicy checkpoint.*not a DynamicsModels"):
        load_model(DynamicsModels, REPO, endpoint=hub_server.url, cache_dir=cache_dir)

    assert downloaded(hub_server) == {"config.json"}


def test_a_model_of_another_task_is_refused_before_its_weights(
    hub_server: HubServer, cache_dir: Path
) -> None:
    push_model(make_dynamics(), REPO, endpoint=hub_server.url)

    with pytest.raises(ValueError, match="for task 'fabco/PegInsertion-v0', not 'fabco/Circle"):
        load_model(
            DynamicsModels,
            REPO,
            endpoint=hub_server.url,
            expected_task=CIRCLE_TRACING_ID,
            cache_dir=cache_dir,
        )

    assert downloaded(hub_server) == {"config.json"}


def test_a_config_without_the_class_tag_is_refused(
    hub_server: HubServer, tmp_path: Path, cache_dir: Path
) -> None:
    make_policy().save_pretrained(tmp_path / "model")
    config = json.loads((tmp_path / "model" / "config.json").read_text())
    del config[CLASS_KEY]
    (tmp_path / "model" / "config.json").write_text(json.dumps(config))
    api = HfApi(endpoint=hub_server.url)
    api.create_repo(REPO)
    api.upload_folder(repo_id=REPO, folder_path=tmp_path / "model")

    with pytest.raises(ValueError, match="not a FABCO checkpoint"):
        load_model(ChunkingPolicy, REPO, endpoint=hub_server.url, cache_dir=cache_dir)
    with pytest.raises(ValueError, match="not a FABCO checkpoint"):
        load_model(ChunkingPolicy, tmp_path / "model")
    assert "model.safetensors" not in downloaded(hub_server)


def test_local_folders_are_checked_the_same_way(tmp_path: Path) -> None:
    policy, models = make_policy(), make_dynamics()
    policy.save_pretrained(tmp_path / "policy")
    models.save_pretrained(tmp_path / "dynamics")

    loaded = load_model(ChunkingPolicy, tmp_path / "policy", expected_task=PEG_INSERTION_ID)
    np.testing.assert_array_equal(outputs(loaded)[0], outputs(policy)[0])
    assert load_model(DynamicsModels, str(tmp_path / "dynamics")).config == models.config
    with pytest.raises(ValueError, match="not a ChunkingPolicy"):
        load_model(ChunkingPolicy, tmp_path / "dynamics")
    with pytest.raises(ValueError, match="not a DynamicsModels"):
        DynamicsModels.from_pretrained(tmp_path / "policy")  # the mixin's loader checks too
    with pytest.raises(ValueError, match="not 'fabco/CircleTracing-v0'"):
        load_model(DynamicsModels, tmp_path / "dynamics", expected_task=CIRCLE_TRACING_ID)
    with pytest.raises(ValueError, match="revision applies to Hub repos only"):
        load_model(ChunkingPolicy, tmp_path / "policy", revision="main")


def test_private_push_creates_a_private_repo(hub_server: HubServer) -> None:
    push_model(make_policy(), REPO, endpoint=hub_server.url, private=True)

    assert hub_server.repo("model", REPO).meta()["private"] is True


@pytest.mark.parametrize(
    ("repo_id", "revision"),
    [
        ("not a repo id", None),
        ("too/many/parts", None),
        ("../escape", None),
        (REPO, "bad..revision"),
        (REPO, "main branch"),
        (REPO, "-rf"),
        (REPO, ""),
    ],
)
def test_invalid_repo_id_or_revision_fails_before_any_network_call(
    hub_server: HubServer, cache_dir: Path, repo_id: str, revision: str | None
) -> None:
    # A string that can only name a local path is reported as a missing folder; the rest
    # as an invalid repo id or revision. Either way, before any request.
    with pytest.raises((ValueError, FileNotFoundError)):
        load_model(
            ChunkingPolicy,
            repo_id,
            revision=revision,
            endpoint=hub_server.url,
            cache_dir=cache_dir,
        )
    if revision is None:
        with pytest.raises(ValueError):
            push_model(make_policy(), repo_id, endpoint=hub_server.url)
    assert hub_server.requests == []


def test_offline_load_is_served_from_the_cache(hub_server: HubServer, cache_dir: Path) -> None:
    policy = make_policy()
    push_model(policy, REPO, endpoint=hub_server.url)
    load_model(ChunkingPolicy, REPO, endpoint=hub_server.url, cache_dir=cache_dir)
    seen = len(hub_server.requests)
    code = textwrap.dedent(
        f"""
        import numpy as np
        from fabco_hub.models import load_model
        from fabco_policies.policy import ChunkingPolicy
        policy = load_model(ChunkingPolicy, {REPO!r})
        np.save("chunk.npy", policy.predict_chunk(np.ones(6)))
        """
    )

    result = subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, "HF_HUB_OFFLINE": "1"},  # HF_HOME comes from the hub_server fixture
        cwd=cache_dir,
        capture_output=True,
        text=True,
        timeout=120,
    )

    assert result.returncode == 0, result.stderr[-3000:]
    np.testing.assert_array_equal(
        np.load(cache_dir / "chunk.npy"), policy.predict_chunk(np.ones(6))
    )
    assert len(hub_server.requests) == seen  # nothing reached the server


def _flip_a_bit_in_the_tensor_data(weights: Path) -> None:
    """Flip one bit in the middle of the tensor data (past the header, which safetensors
    checks itself)."""
    data = bytearray(weights.read_bytes())
    header = 8 + int.from_bytes(data[:8], "little")
    data[header + (len(data) - header) // 2] ^= 0x10
    weights.write_bytes(bytes(data))


def test_save_records_the_sha256_of_the_weights(tmp_path: Path) -> None:
    make_policy().save_pretrained(tmp_path)
    config = json.loads((tmp_path / "config.json").read_text())
    assert config[HASH_KEY] == {"model.safetensors": file_sha256(tmp_path / "model.safetensors")}


@pytest.mark.parametrize("kind", ["dynamics", "policy"])
def test_a_flipped_bit_in_the_weights_is_refused(tmp_path: Path, kind: str) -> None:
    model = MAKERS[kind]()
    model.save_pretrained(tmp_path)
    _flip_a_bit_in_the_tensor_data(tmp_path / "model.safetensors")

    for load in (
        lambda: load_model(type(model), tmp_path),
        lambda: type(model).from_pretrained(tmp_path),
    ):
        with pytest.raises(ValueError, match="model.safetensors does not match the sha256") as err:
            load()
        assert "\n" not in str(err.value) and str(tmp_path) in str(err.value)


def test_weights_damaged_on_the_hub_are_refused(hub_server: HubServer, cache_dir: Path) -> None:
    sha = push_model(make_policy(), REPO, endpoint=hub_server.url)
    stored = hub_server.repo("model", REPO).files(sha)["model.safetensors"]
    _flip_a_bit_in_the_tensor_data(stored)

    with pytest.raises(ValueError, match="model.safetensors does not match the sha256"):
        load_model(ChunkingPolicy, REPO, endpoint=hub_server.url, cache_dir=cache_dir)


def test_a_model_saved_without_a_hash_loads_with_a_note(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    policy = make_policy()
    policy.save_pretrained(tmp_path)
    config = json.loads((tmp_path / "config.json").read_text())
    del config[HASH_KEY]
    (tmp_path / "config.json").write_text(json.dumps(config))

    loaded = load_model(ChunkingPolicy, tmp_path)

    np.testing.assert_array_equal(outputs(loaded)[0], outputs(policy)[0])
    notes = [r.getMessage() for r in caplog.records if "loaded unverified" in r.getMessage()]
    assert len(notes) == 1 and "no sha256 of model.safetensors" in notes[0]
