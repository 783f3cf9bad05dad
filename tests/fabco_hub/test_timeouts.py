"""Every Hub call is bounded: a server that accepts and never answers, or a port nobody listens
on, ends the call in one clear line within its deadline, with nothing else on stderr."""

from __future__ import annotations

import shutil
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from fabco_hub.datasets import HubPushError, pull_dataset, push_dataset
from fabco_hub.http import HubTimeouts, HubUnavailableError
from fabco_hub.models import load_model, push_model
from fabco_pipelines.dataset_cli import main as dataset_cli
from fabco_policies.policy import ChunkingPolicy

from support.dataset_factory import make_fabco_dataset
from support.models import make_policy

REPO = "fabco/silent"


class SilentServer:
    """A loopback TCP server that accepts connections and never sends a byte.

    It holds every connection open until ``stop()`` or, at the latest, ``lifetime_s`` after
    it started (so it ends by itself even if a test forgets it).
    """

    def __init__(self, lifetime_s: float = 60.0) -> None:
        self._sock = socket.create_server(("127.0.0.1", 0))
        self._sock.settimeout(0.05)
        self._stop = threading.Event()
        self._lifetime_s = lifetime_s
        self.accepted = 0
        self._held: list[socket.socket] = []
        self._thread = threading.Thread(target=self._serve, daemon=True)
        host, port = self._sock.getsockname()[:2]
        self.url = f"http://{host}:{port}"

    def _serve(self) -> None:
        stop_at = threading.Timer(self._lifetime_s, self._stop.set)
        stop_at.daemon = True
        stop_at.start()
        try:
            while not self._stop.is_set():
                try:
                    conn, _ = self._sock.accept()
                except TimeoutError:
                    continue
                self.accepted += 1
                self._held.append(conn)
        finally:
            stop_at.cancel()
            for conn in self._held:
                conn.close()
            self._sock.close()

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


@pytest.fixture
def silent() -> Iterator[SilentServer]:
    server = SilentServer()
    server.start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def demo_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fabco_dataset(tmp_path_factory.mktemp("template") / "demos", REPO)


def _one_line(err: BaseException) -> str:
    text = str(err)
    assert "\n" not in text, text
    return text


def test_push_to_a_silent_hub_retries_then_names_the_endpoint(
    silent: SilentServer, demo_template: Path, tmp_path: Path
) -> None:
    root = tmp_path / "demos"
    shutil.copytree(demo_template, root)

    with pytest.raises(HubPushError) as err:
        push_dataset(root, REPO, endpoint=silent.url, timeout=0.3, max_attempts=2)

    text = _one_line(err.value)
    assert silent.url in text and "after 2 attempt(s)" in text and "Timeout" in text
    assert "nothing was pushed" in text
    assert silent.accepted >= 2  # the retry ran: a second request reached the server


def test_pull_from_a_silent_hub_retries_and_writes_nothing(
    silent: SilentServer, tmp_path: Path
) -> None:
    root = tmp_path / "pulled"

    with pytest.raises(HubUnavailableError) as err:
        pull_dataset(
            REPO,
            root,
            endpoint=silent.url,
            cache_dir=tmp_path / "cache",
            timeout=HubTimeouts(connect=1.0, read=0.3),
            max_attempts=2,
        )

    text = _one_line(err.value)
    assert silent.url in text and "after 2 attempt(s)" in text
    assert "0.3 s read" in text
    assert silent.accepted >= 2
    assert not root.exists()


def test_model_push_to_a_silent_hub_is_bounded(silent: SilentServer) -> None:
    with pytest.raises(HubUnavailableError, match="create the model repo") as err:
        push_model(make_policy(), REPO, endpoint=silent.url, timeout=0.3, max_attempts=2)
    assert silent.url in _one_line(err.value) and "after 2 attempt(s)" in str(err.value)
    assert silent.accepted >= 2


def test_model_load_from_a_silent_hub_is_bounded(silent: SilentServer, tmp_path: Path) -> None:
    with pytest.raises(HubUnavailableError, match="config.json of model repo") as err:
        load_model(
            ChunkingPolicy,
            REPO,
            endpoint=silent.url,
            cache_dir=tmp_path / "cache",
            timeout=0.3,
            max_attempts=1,
        )
    assert silent.url in _one_line(err.value)
    assert silent.accepted >= 1


def _refused_url() -> str:
    """The URL of a loopback port nobody listens on (bound, then closed)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        host, port = sock.getsockname()[:2]
    return f"http://{host}:{port}"


DEADLINE_S = 2.5
MARGIN_S = 1.0
"""Slack over the deadline for the client's own work (building requests, tearing down)."""


def _calls(url: str, demos: Path, tmp: Path) -> dict[str, Callable[[], object]]:
    # many attempts allowed, so that the deadline, not the attempts, ends the silent case
    timeouts = HubTimeouts(connect=1.0, read=1.0, deadline=DEADLINE_S)
    bounds = {"timeout": timeouts, "max_attempts": 10}
    return {
        "pull_dataset": lambda: pull_dataset(
            REPO, tmp / "pulled", endpoint=url, cache_dir=tmp / "cache", **bounds
        ),
        "push_dataset": lambda: push_dataset(demos, REPO, endpoint=url, **bounds),
        "load_model": lambda: load_model(
            ChunkingPolicy, REPO, endpoint=url, cache_dir=tmp / "cache", **bounds
        ),
        "push_model": lambda: push_model(make_policy(), REPO, endpoint=url, **bounds),
    }


@pytest.mark.parametrize("call", ["pull_dataset", "push_dataset", "load_model", "push_model"])
@pytest.mark.parametrize("hub", ["refused", "silent"])
def test_a_dead_hub_ends_the_call_within_its_deadline_in_one_line(
    hub: str,
    call: str,
    silent: SilentServer,
    demo_template: Path,
    tmp_path: Path,
    capfd: pytest.CaptureFixture[str],
) -> None:
    url = silent.url if hub == "silent" else _refused_url()
    demos = tmp_path / "demos"
    shutil.copytree(demo_template, demos)
    run = _calls(url, demos, tmp_path)[call]
    capfd.readouterr()

    start = time.monotonic()
    with pytest.raises(HubUnavailableError) as err:
        run()
    wall = time.monotonic() - start

    text = _one_line(err.value)
    assert url in text and f"deadline {DEADLINE_S:g} s" in text, text
    assert wall <= DEADLINE_S + MARGIN_S, f"{call} against a {hub} Hub took {wall:.2f} s"
    if hub == "silent":
        assert "deadline 2.5 s spent" in text, text  # the budget, not the attempts, ended it
    assert capfd.readouterr().err == ""  # no warning per request or retry
    assert not (tmp_path / "pulled").exists()


@pytest.mark.parametrize("command", ["pull", "validate"])
def test_the_cli_prints_one_line_when_the_deadline_is_spent(
    command: str,
    silent: SilentServer,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capfd: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("HF_HUB_ETAG_TIMEOUT", "1")
    monkeypatch.setenv("HF_HUB_DOWNLOAD_TIMEOUT", "1")
    monkeypatch.setenv("FABCO_HUB_DEADLINE", "2")
    if command == "pull":
        argv = ["pull", "--repo-id", REPO, "--root", str(tmp_path / "pulled")]
    else:
        argv = ["validate", REPO]
    argv += ["--endpoint", silent.url]

    start = time.monotonic()
    status = dataset_cli(argv)
    wall = time.monotonic() - start

    err = capfd.readouterr().err
    assert status == 1
    assert len(err.splitlines()) == 1, err
    assert silent.url in err and "deadline 2 s spent" in err, err
    assert wall <= 2 + MARGIN_S, f"fabco-dataset {command} took {wall:.2f} s"


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf"), "10", True])
def test_timeouts_must_be_positive_finite_seconds(bad: object) -> None:
    with pytest.raises(ValueError, match="timeout must be seconds > 0"):
        HubTimeouts.of(bad)  # type: ignore[arg-type]


def test_timeout_defaults_follow_huggingface_hub_variables(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("HF_HUB_ETAG_TIMEOUT", raising=False)
    monkeypatch.delenv("HF_HUB_DOWNLOAD_TIMEOUT", raising=False)
    monkeypatch.delenv("FABCO_HUB_DEADLINE", raising=False)
    assert HubTimeouts() == HubTimeouts(10.0, 60.0, 180.0)
    monkeypatch.setenv("HF_HUB_ETAG_TIMEOUT", "2")
    monkeypatch.setenv("HF_HUB_DOWNLOAD_TIMEOUT", "5.5")
    assert HubTimeouts() == HubTimeouts(2.0, 5.5, 16.5)
    monkeypatch.setenv("FABCO_HUB_DEADLINE", "7")
    assert HubTimeouts().deadline == 7.0 and HubTimeouts.of(1.0).deadline == 7.0
    monkeypatch.setenv("HF_HUB_DOWNLOAD_TIMEOUT", "soon")
    with pytest.raises(ValueError, match="HF_HUB_DOWNLOAD_TIMEOUT='soon'"):
        HubTimeouts()


@pytest.mark.parametrize("bad", [0, -1, float("inf"), "10"])
def test_deadline_must_be_positive_finite_seconds(bad: object) -> None:
    with pytest.raises(ValueError, match="Hub deadline must be seconds > 0"):
        HubTimeouts(1.0, 1.0, bad)  # type: ignore[arg-type]
