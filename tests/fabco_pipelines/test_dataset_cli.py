"""The ``fabco-dataset`` command: validate, inspect, plot, push, pull (``record``: see the
session tests). In-process through ``main(argv)``, and once through the console script."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from huggingface_hub import HfApi

from fabco_datasets.episodes import load_episodes
from fabco_datasets.schema import SIDECAR_PATH
from fabco_pipelines.dataset_cli import main

from support.dataset_factory import make_fabco_dataset, make_plain_dataset
from support.hub_server import HubServer, hub_server_fixture  # noqa: F401

REPO = "fabco/cli-demos"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2-episode demonstration dataset (read-only: copy it before changing it)."""
    return make_fabco_dataset(tmp_path_factory.mktemp("cli") / "demos", REPO)


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fabco_dataset(
        tmp_path_factory.mktemp("cli") / "robot", "fabco/cli-robot", kind="robot", lengths=(6, 8)
    )


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_validate_a_good_folder(demos: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["validate", str(demos)], capsys)

    assert code == 0
    assert out.strip() == f"{demos}: a valid FABCO dataset"


def test_validate_prints_one_line_per_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plain = make_plain_dataset(tmp_path / "plain")

    code, out, err = run(["validate", str(plain)], capsys)

    assert code == 1
    lines = out.splitlines()
    assert "meta/fabco.json (FABCO sidecar): missing" in lines
    assert any(
        line.startswith("meta/info.json: features match neither FABCO schema") for line in lines
    )
    assert f"{len(lines)} problem(s)" in err


def test_validate_a_repo(
    hub_server: HubServer, demos: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(
        ["push", "--root", str(demos), "--repo-id", REPO, "--endpoint", hub_server.url], capsys
    )
    assert code == 0, err
    plain = make_plain_dataset(tmp_path / "plain", "someone/plain")
    api = HfApi(endpoint=hub_server.url)
    api.create_repo("someone/plain", repo_type="dataset")
    api.upload_folder(repo_id="someone/plain", folder_path=plain, repo_type="dataset")

    good = run(["validate", REPO, "--endpoint", hub_server.url], capsys)
    bad = run(
        ["validate", "someone/plain", "--revision", "main", "--endpoint", hub_server.url], capsys
    )

    assert good[0] == 0 and good[1].strip() == f"{REPO}@v3.0: a valid FABCO dataset"
    assert bad[0] == 1 and "meta/fabco.json (FABCO sidecar): missing" in bad[1].splitlines()


def test_validate_a_missing_repo_is_a_problem(
    hub_server: HubServer, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(["validate", "nobody/nothing", "--endpoint", hub_server.url], capsys)

    assert code == 1
    assert "RepositoryNotFoundError" in err


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["inspect"],
        ["nonsense"],
        ["plot", "ROOT"],
        ["validate", "not a folder nor a repo"],
        ["validate", REPO, "--revision", "bad..rev"],
        ["push", "--root", "ROOT", "--repo-id", "too/many/parts"],
        ["pull", "--repo-id", REPO, "--root", "out", "--revision", "-rf"],
        ["inspect", "/no/such/folder"],
    ],
)
def test_usage_errors_exit_2_before_any_network_call(
    hub_server: HubServer, argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(argv, capsys)

    assert code == 2
    assert "error" in err
    assert hub_server.requests == []


def test_local_folder_with_repo_options_is_a_usage_error(
    demos: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(["validate", str(demos), "--revision", "main"], capsys)[0] == 2


def test_inspect_demonstrations(demos: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["inspect", str(demos)], capsys)

    assert code == 0
    lines = out.splitlines()
    assert lines[0] == f"{demos}: demonstrations, task fabco/PegInsertion-v0, 2 episodes, 21 frames"
    assert lines[1].split() == [
        "episode",
        "length",
        "mean",
        "f_t",
        "weight",
        "vibration",
        "condition",
        "subject",
        "demo",
    ]
    for row, ep in zip(lines[3:5], load_episodes(demos), strict=True):
        assert row.split() == [
            str(ep["episode_index"]),
            str(len(ep["feasibility"])),
            f"{ep['feasibility'].mean():.3f}",
            f"{ep['weight'].mean():.0%}",
            f"{(ep['haptic.pwm'] > 0).mean():.0%}",
            "visual",
            "0",
            str(ep["episode_index"]),
        ]


def test_inspect_robot_data_shows_speed(robot: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["inspect", str(robot)], capsys)

    assert code == 0
    lines = out.splitlines()
    assert "robot data" in lines[0] and "2 episodes, 14 frames" in lines[0]
    assert lines[1].split() == ["episode", "length", "mean", "speed", "(m/s)"]
    poses = load_episodes(robot)[1]["observation.state"][:, :3]
    speed = np.linalg.norm(np.diff(poses, axis=0), axis=1).mean() * 20
    assert lines[4].split() == ["1", "8", f"{speed:.3f}"]


def test_inspect_without_a_sidecar_is_a_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plain = make_plain_dataset(tmp_path / "plain")

    code, _, err = run(["inspect", str(plain)], capsys)

    assert code == 1
    assert "no FABCO sidecar" in err


def test_plot_writes_a_png(demos: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    output = tmp_path / "figs" / "ep1.png"

    code, out, _ = run(["plot", str(demos), "--episode", "1", "--output", str(output)], capsys)

    assert code == 0
    assert out.strip() == f"wrote {output}"
    assert output.read_bytes()[:8] == PNG_MAGIC


def test_plot_default_output_and_bad_episodes(
    demos: Path, robot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "session" / "demos"
    shutil.copytree(demos, root)

    assert run(["plot", str(root), "--episode", "0"], capsys)[0] == 0
    assert (tmp_path / "session" / "figures" / "demos_episode000.png").is_file()
    code, _, err = run(["plot", str(root), "--episode", "7"], capsys)
    assert code == 1 and "no episode 7" in err
    code, _, err = run(["plot", str(robot), "--episode", "0"], capsys)
    assert code == 1 and "robot data" in err


def test_push_of_an_invalid_dataset_is_a_problem(
    hub_server: HubServer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plain = make_plain_dataset(tmp_path / "plain")

    code, _, err = run(
        ["push", "--root", str(plain), "--repo-id", REPO, "--endpoint", hub_server.url], capsys
    )

    assert code == 1
    assert "refusing to push" in err
    assert hub_server.requests == []


def test_push_and_pull_through_the_console_script(
    hub_server: HubServer, demos: Path, tmp_path: Path
) -> None:
    """The installed ``fabco-dataset`` (the pull runs in a subprocess so that it uses the
    fixture's ``HF_HOME`` cache, which huggingface_hub reads at import)."""
    script = Path(sys.executable).parent / "fabco-dataset"
    endpoint = ["--endpoint", hub_server.url]
    assert main(["push", "--root", str(demos), "--repo-id", REPO, *endpoint]) == 0

    pulled = subprocess.run(
        [str(script), "pull", "--repo-id", REPO, "--root", str(tmp_path / "pulled"), *endpoint],
        capture_output=True,
        text=True,
        timeout=120,
    )

    assert pulled.returncode == 0, pulled.stderr[-2000:]
    summary, commit = pulled.stdout.splitlines()[-2:]
    assert summary == f"pulled {REPO}@v3.0 into {tmp_path / 'pulled'} (2 episodes, 21 frames)"
    assert commit == f"commit {hub_server.head('dataset', REPO, 'v3.0')}"
    assert json.loads((tmp_path / "pulled" / SIDECAR_PATH).read_text()) == json.loads(
        (demos / SIDECAR_PATH).read_text()
    )
    assert main(["pull", "--repo-id", REPO, "--root", str(tmp_path / "pulled"), *endpoint]) == 1
