"""Nothing pulled from a Hub executes code: only JSON, parquet, safetensors (and Markdown cards)
are downloaded; code and pickles in a repo are never fetched. Repo ids, revisions and a
model's class and task are checked in ``test_hub_models.py`` and ``test_hub.py``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from huggingface_hub import CommitOperationAdd, HfApi

from fabco_hub.datasets import pull_dataset, push_dataset
from fabco_hub.models import MODEL_FILES, load_model, push_model
from fabco_pipelines.dataset_cli import main
from fabco_policies.policy import ChunkingPolicy

from support.dataset_factory import make_fabco_dataset
from support.hub_server import HubServer, hub_server_fixture  # noqa: F401
from support.models import downloaded, make_policy

MODEL_REPO = "fabco/peg-policy"
DATASET_REPO = "fabco/peg-demos"
UNSAFE = {
    "modeling_fabco.py": b"import os\nos.system('touch pwned')\n",
    "pytorch_model.bin": b"not loaded: a pickle would run code",
    "weights.pkl": b"not loaded either",
    "code/env.py": b"def make_env(): ...\n",
}
"""Files a malicious (or careless) repo may hold; their content never matters: never fetched."""


@pytest.fixture
def cache_dir(tmp_path: Path) -> Path:
    return tmp_path / "hf_home" / "hub"


def _add_files(hub: HubServer, repo_id: str, files: dict[str, bytes], repo_type: str) -> None:
    HfApi(endpoint=hub.url).create_commit(
        repo_id,
        [CommitOperationAdd(path, content) for path, content in files.items()],
        repo_type=repo_type,
        commit_message="add unsafe files",
    )


def test_code_and_pickles_in_a_model_repo_are_never_downloaded(
    hub_server: HubServer, cache_dir: Path
) -> None:
    policy = make_policy()
    push_model(policy, MODEL_REPO, endpoint=hub_server.url)
    _add_files(hub_server, MODEL_REPO, UNSAFE, "model")

    loaded = load_model(ChunkingPolicy, MODEL_REPO, endpoint=hub_server.url, cache_dir=cache_dir)

    assert loaded.config == policy.config
    assert downloaded(hub_server) == set(MODEL_FILES)
    on_disk = {p.name for p in cache_dir.rglob("*") if p.is_file()}
    assert not on_disk & {Path(name).name for name in UNSAFE}


def test_a_model_with_only_pickled_weights_is_refused_unread(
    hub_server: HubServer, tmp_path: Path, cache_dir: Path
) -> None:
    folder = tmp_path / "pickled"
    make_policy().save_pretrained(folder)
    (folder / "model.safetensors").unlink()
    (folder / "pytorch_model.bin").write_bytes(UNSAFE["pytorch_model.bin"])
    api = HfApi(endpoint=hub_server.url)
    api.create_repo(MODEL_REPO)
    api.upload_folder(repo_id=MODEL_REPO, folder_path=folder)

    with pytest.raises(FileNotFoundError, match="no model.safetensors.*never loaded"):
        load_model(ChunkingPolicy, MODEL_REPO, endpoint=hub_server.url, cache_dir=cache_dir)
    with pytest.raises(FileNotFoundError, match="no model.safetensors"):
        load_model(ChunkingPolicy, folder)
    with pytest.raises(FileNotFoundError):  # the mixin's loader has no pickle fallback either
        ChunkingPolicy.from_pretrained(folder)

    assert "pytorch_model.bin" not in downloaded(hub_server)


def test_push_model_removes_stale_files_from_the_repo(hub_server: HubServer) -> None:
    HfApi(endpoint=hub_server.url).create_repo(MODEL_REPO)
    _add_files(hub_server, MODEL_REPO, UNSAFE, "model")

    push_model(make_policy(), MODEL_REPO, endpoint=hub_server.url)

    assert set(hub_server.snapshot_bytes("model", MODEL_REPO)) == {*MODEL_FILES, ".gitattributes"}


@pytest.fixture
def unsafe_dataset_repo(hub_server: HubServer, tmp_path_factory: pytest.TempPathFactory) -> str:
    """A pushed FABCO dataset whose ``main`` also holds code and pickles; returns its sha."""
    root = make_fabco_dataset(tmp_path_factory.mktemp("unsafe") / "demos", DATASET_REPO)
    push_dataset(root, DATASET_REPO, endpoint=hub_server.url)
    _add_files(hub_server, DATASET_REPO, UNSAFE | {"meta/evil.pkl": b"x"}, "dataset")
    shutil.rmtree(root)
    sha = hub_server.head("dataset", DATASET_REPO)
    assert sha is not None
    hub_server.requests.clear()
    return sha


def test_code_and_pickles_in_a_dataset_repo_are_never_downloaded(
    hub_server: HubServer, unsafe_dataset_repo: str, tmp_path: Path, cache_dir: Path
) -> None:
    ds = pull_dataset(
        DATASET_REPO, tmp_path / "pulled", "main", endpoint=hub_server.url, cache_dir=cache_dir
    )

    assert ds.meta.total_episodes == 2
    fetched = downloaded(hub_server)
    assert fetched and all(name.endswith((".json", ".parquet", ".md")) for name in fetched)
    on_disk = [p.name for d in (tmp_path / "pulled", cache_dir) for p in d.rglob("*")]
    assert "info.json" in on_disk
    assert not any(name.endswith((".py", ".pkl", ".bin")) for name in on_disk)


def test_validate_of_a_repo_downloads_only_data(
    hub_server: HubServer, unsafe_dataset_repo: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        ["validate", DATASET_REPO, "--revision", unsafe_dataset_repo, "--endpoint", hub_server.url]
    )

    assert code == 0, capsys.readouterr()
    assert not any(name.endswith((".py", ".pkl", ".bin")) for name in downloaded(hub_server))


def test_a_hub_serving_traversal_or_absolute_names_writes_nothing_outside(
    hub_server: HubServer, tmp_path: Path, cache_dir: Path
) -> None:
    source = make_fabco_dataset(tmp_path / "source", DATASET_REPO)
    push_dataset(source, DATASET_REPO, endpoint=hub_server.url)
    absolute = tmp_path / "elsewhere" / "absolute.json"
    evil = {
        "../escaped.json": b"{}",
        "../../escaped_twice.json": b"{}",
        "data/../../escaped_nested.parquet": b"PAR1",
        str(absolute): b"{}",
        "meta\\..\\..\\escaped_windows.json": b"{}",
    }
    hub_server.serve_unsafe_names(evil)
    work = tmp_path / "work"
    work.mkdir()
    before = {p for p in tmp_path.rglob("*") if "hub_storage" not in p.parts}

    with pytest.raises(ValueError, match=f"at {hub_server.url} lists a file name that is not safe"):
        pull_dataset(DATASET_REPO, work / "pulled", endpoint=hub_server.url, cache_dir=cache_dir)

    after = {p for p in tmp_path.rglob("*") if "hub_storage" not in p.parts}
    assert not absolute.exists()
    assert not (work / "pulled").exists()
    hf_home = cache_dir.parent  # the download cache: only what huggingface_hub keeps there
    assert {p for p in after - before if p != hf_home and hf_home not in p.parents} == set()
    names = {p.name for p in tmp_path.parent.rglob("escaped*")}
    assert names == set()
