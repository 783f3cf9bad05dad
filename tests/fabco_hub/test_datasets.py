"""Push/pull of FABCO datasets against a local Hub-compatible server, with the real client."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
import yaml
from huggingface_hub import HfApi, hf_hub_download
from lerobot.datasets import LeRobotDataset

from fabco_datasets.schema import SIDECAR_PATH
from fabco_hub.datasets import HubPushError, dataset_card, pull_dataset, push_dataset

from support.dataset_factory import make_fabco_dataset, make_plain_dataset, write_sidecar
from support.hub_server import HubServer, hub_server_fixture  # noqa: F401

REPO = "fabco/peg-demos"


@pytest.fixture(scope="module")
def demo_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fabco_dataset(tmp_path_factory.mktemp("template") / "demos", REPO)


@pytest.fixture
def demo_root(demo_template: Path, tmp_path: Path) -> Path:
    """A fresh copy of a 2-episode demonstration dataset."""
    root = tmp_path / "local" / "demos"
    shutil.copytree(demo_template, root)
    return root


@pytest.fixture
def cache_dir(tmp_path: Path) -> Path:
    """The hub cache under the fixture's ``HF_HOME`` (in-process calls must pass it)."""
    return tmp_path / "hf_home" / "hub"


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _set_condition(root: Path, condition: str) -> None:
    sidecar = json.loads((root / SIDECAR_PATH).read_text())
    sidecar["episodes"]["0"]["condition"] = condition
    write_sidecar(root, sidecar)


def _run_python(code: str, env: dict[str, str]) -> str:
    """Run ``code`` in a fresh interpreter (env vars read at import time take effect there)."""
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_push_then_pull_round_trip(
    hub_server: HubServer,
    demo_root: Path,
    tmp_path: Path,
    cache_dir: Path,
) -> None:
    sha = push_dataset(demo_root, REPO, endpoint=hub_server.url)

    assert hub_server.head("dataset", REPO) == sha
    assert hub_server.head("dataset", REPO, "v3.0") == sha
    # the card was validated by this endpoint, not by a hard-coded huggingface.co
    assert ("POST", "/api/validate-yaml") in hub_server.requests
    remote = hub_server.snapshot_bytes("dataset", REPO, "v3.0")
    assert set(remote) == set(_files(demo_root)) | {"README.md", ".gitattributes"}

    pulled = pull_dataset(REPO, tmp_path / "pulled", endpoint=hub_server.url, cache_dir=cache_dir)

    pulled_files = _files(tmp_path / "pulled")
    assert pulled_files.pop("README.md") == remote["README.md"]
    assert pulled_files == _files(demo_root)
    original = LeRobotDataset(REPO, root=demo_root)
    assert len(pulled) == len(original) == 21
    assert pulled.meta.total_episodes == 2
    for i in range(len(original)):
        a, b = original[i], pulled[i]
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]) if torch.is_tensor(a[key]) else a[key] == b[key]


def test_card_documents_schema_parameters_and_provenance(demo_root: Path) -> None:
    card = dataset_card(demo_root, REPO)

    front, body = card.removeprefix("---\n").split("\n---\n", 1)
    metadata = yaml.safe_load(front)
    assert metadata["task_categories"] == ["robotics"]
    assert "LeRobot" in metadata["tags"]
    assert metadata["configs"][0]["data_files"] == "data/*/*.parquet"
    assert "| `feasibility.pose` | float32 | (6) | x, y, z, roll, pitch, yaw |" in body
    assert "| `haptic.pwm` | float32 | (1) |" in body
    assert "fabco/PegInsertion-v0" in body
    assert "| 0 | visual | 0 | 0 | 0.005, 0.005, 0.005, 0.05, 0.05, 0.05 | 0.7 | 10 | 0.7 |" in body
    assert "## How the data were made" in body
    assert "inverse dynamics model" in body


def test_pull_by_revision(
    hub_server: HubServer,
    demo_root: Path,
    tmp_path: Path,
    cache_dir: Path,
) -> None:
    first = push_dataset(demo_root, REPO, endpoint=hub_server.url)
    _set_condition(demo_root, "haptic")
    second = push_dataset(demo_root, REPO, endpoint=hub_server.url)
    assert first != second
    assert hub_server.head("dataset", REPO, "v3.0") == second

    old = pull_dataset(REPO, tmp_path / "old", first, endpoint=hub_server.url, cache_dir=cache_dir)
    new = pull_dataset(REPO, tmp_path / "new", endpoint=hub_server.url, cache_dir=cache_dir)

    def condition(root: Path) -> str:
        return json.loads((root / SIDECAR_PATH).read_text())["episodes"]["0"]["condition"]

    assert condition(old.root) == "visual"
    assert condition(new.root) == "haptic"
    assert old.revision == first


def test_push_mirrors_the_dataset_exactly(
    hub_server: HubServer,
    demo_root: Path,
    tmp_path: Path,
) -> None:
    push_dataset(demo_root, REPO, endpoint=hub_server.url)
    robot = make_fabco_dataset(tmp_path / "robot", REPO, kind="robot", lengths=(5,))
    push_dataset(robot, REPO, endpoint=hub_server.url)

    remote = hub_server.snapshot_bytes("dataset", REPO, "v3.0")
    assert set(remote) == set(_files(robot)) | {"README.md", ".gitattributes"}
    assert {k: remote[k] for k in _files(robot)} == _files(robot)


def test_pull_of_a_non_fabco_repo_names_what_is_missing(
    hub_server: HubServer,
    tmp_path: Path,
    cache_dir: Path,
) -> None:
    plain = make_plain_dataset(tmp_path / "plain", "someone/plain")
    api = HfApi(endpoint=hub_server.url)
    api.create_repo("someone/plain", repo_type="dataset")
    api.upload_folder(repo_id="someone/plain", folder_path=plain, repo_type="dataset")
    api.create_tag("someone/plain", tag="v3.0", repo_type="dataset")

    with pytest.raises(ValueError, match="not a FABCO dataset") as err:
        pull_dataset(
            "someone/plain", tmp_path / "out", endpoint=hub_server.url, cache_dir=cache_dir
        )

    assert "meta/fabco.json" in str(err.value)
    assert "feasibility, feasibility.pose, weight, haptic.pwm" in str(err.value)
    assert not (tmp_path / "out").exists()


def test_push_refuses_an_invalid_dataset_before_any_network_call(
    hub_server: HubServer,
    tmp_path: Path,
) -> None:
    plain = make_plain_dataset(tmp_path / "plain")

    with pytest.raises(ValueError, match="refusing to push"):
        push_dataset(plain, REPO, endpoint=hub_server.url)
    assert hub_server.requests == []


def test_dropped_commit_is_retried(
    hub_server: HubServer,
    demo_root: Path,
) -> None:
    push_dataset(demo_root, REPO, endpoint=hub_server.url)
    _set_condition(demo_root, "haptic")
    attempts = hub_server.commit_attempts
    hub_server.drop_next_commits(1)

    sha = push_dataset(demo_root, REPO, endpoint=hub_server.url)

    assert hub_server.commit_attempts == attempts + 2
    assert hub_server.head("dataset", REPO) == hub_server.head("dataset", REPO, "v3.0") == sha
    remote = hub_server.snapshot_bytes("dataset", REPO)
    assert remote[SIDECAR_PATH] == (demo_root / SIDECAR_PATH).read_bytes()


def test_persistently_dropped_commit_is_reported_and_remote_stays_whole(
    hub_server: HubServer,
    demo_root: Path,
) -> None:
    first = push_dataset(demo_root, REPO, endpoint=hub_server.url)
    before = hub_server.snapshot_bytes("dataset", REPO)
    commits = sorted(p.name for p in (hub_server.repo("dataset", REPO).dir / "commits").iterdir())
    _set_condition(demo_root, "haptic")
    hub_server.drop_next_commits(2)

    with pytest.raises(HubPushError, match="after 2 attempt.*remote keeps its previous commit"):
        push_dataset(demo_root, REPO, endpoint=hub_server.url, max_attempts=2)

    assert hub_server.head("dataset", REPO) == hub_server.head("dataset", REPO, "v3.0") == first
    assert hub_server.snapshot_bytes("dataset", REPO) == before
    repo_dir = hub_server.repo("dataset", REPO).dir
    assert sorted(p.name for p in (repo_dir / "commits").iterdir()) == commits
    assert sorted(p.name for p in repo_dir.iterdir()) == ["commits", "repo.json"]


def test_offline_pull_is_served_from_the_cache(
    hub_server: HubServer,
    demo_root: Path,
    tmp_path: Path,
    cache_dir: Path,
) -> None:
    push_dataset(demo_root, REPO, endpoint=hub_server.url)
    pull_dataset(REPO, tmp_path / "online", endpoint=hub_server.url, cache_dir=cache_dir)
    seen = len(hub_server.requests)

    out = _run_python(
        f"""
        from fabco_hub.datasets import pull_dataset
        ds = pull_dataset({REPO!r}, {str(tmp_path / "offline")!r})
        print(len(ds), ds.meta.total_episodes)
        """,
        {"HF_HUB_OFFLINE": "1"},  # HF_HOME comes from the hub_server fixture
    )

    assert out.split()[-2:] == ["21", "2"]
    assert len(hub_server.requests) == seen  # nothing reached the server
    assert _files(tmp_path / "offline") == _files(tmp_path / "online")


def test_plain_lerobot_loads_a_pushed_dataset_from_the_hub(
    hub_server: HubServer,
    demo_root: Path,
) -> None:
    """lerobot's own Hub calls use the default endpoint: ``HF_ENDPOINT`` set before import."""
    push_dataset(demo_root, REPO, endpoint=hub_server.url)

    out = _run_python(
        f"""
        from lerobot.datasets import LeRobotDataset
        ds = LeRobotDataset({REPO!r})
        print(ds.revision, len(ds), float(ds[3]["feasibility"]))
        """,
        {},  # HF_ENDPOINT and HF_LEROBOT_HOME come from the hub_server fixture
    )

    expected = LeRobotDataset(REPO, root=demo_root)[3]["feasibility"]
    revision, frames, feasibility = out.split()[-3:]
    assert (revision, frames) == ("v3.0", "21")
    assert float(feasibility) == pytest.approx(float(expected))
    assert ("GET", f"/api/datasets/{REPO}/refs") in hub_server.requests


@pytest.mark.parametrize(
    ("repo_id", "revision"),
    [
        ("not a repo id", None),
        ("too/many/parts", None),
        (REPO, "bad..revision"),
        (REPO, "main branch"),
        (REPO, "-rf"),
        (REPO, "refs/heads/x.lock"),
        (REPO, ""),
    ],
)
def test_invalid_repo_id_or_revision_fails_before_any_network_call(
    hub_server: HubServer,
    tmp_path: Path,
    cache_dir: Path,
    repo_id: str,
    revision: str | None,
) -> None:
    with pytest.raises(ValueError):
        pull_dataset(repo_id, tmp_path / "out", revision, hub_server.url, cache_dir=cache_dir)
    if revision is None:
        with pytest.raises(ValueError):
            push_dataset(tmp_path, repo_id, endpoint=hub_server.url)
    assert hub_server.requests == []


def test_pull_into_a_non_empty_root_is_refused(
    hub_server: HubServer,
    demo_root: Path,
) -> None:
    with pytest.raises(FileExistsError):
        pull_dataset(REPO, demo_root, endpoint=hub_server.url)
    assert hub_server.requests == []


def test_server_serves_model_repos(
    hub_server: HubServer,
    cache_dir: Path,
) -> None:
    api = HfApi(endpoint=hub_server.url)
    api.create_repo("fabco/idm")
    sha = api.upload_file(
        path_or_fileobj=b'{"hidden": 64}', path_in_repo="config.json", repo_id="fabco/idm"
    ).oid

    path = hf_hub_download(
        "fabco/idm", "config.json", revision=sha, endpoint=hub_server.url, cache_dir=cache_dir
    )

    assert json.loads(Path(path).read_text()) == {"hidden": 64}
    assert ("HEAD", f"/fabco/idm/resolve/{sha}/config.json") in hub_server.requests
