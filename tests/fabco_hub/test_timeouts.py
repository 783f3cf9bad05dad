"""Every Hub call is bounded: a server that accepts and never answers ends in one clear line."""

from __future__ import annotations

import shutil
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from fabco_hub.datasets import HubPushError, pull_dataset, push_dataset
from fabco_hub.http import HubTimeouts, HubUnavailableError
from fabco_hub.models import load_model, push_model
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


@pytest.mark.slow
def test_model_load_from_a_silent_hub_is_bounded(silent: SilentServer, tmp_path: Path) -> None:
    # hf_hub_download retries a failed metadata request itself, with backoff (about 23 s)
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
    assert silent.accepted >= 2


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf"), "10", True])
def test_timeouts_must_be_positive_finite_seconds(bad: object) -> None:
    with pytest.raises(ValueError, match="timeout must be seconds > 0"):
        HubTimeouts.of(bad)  # type: ignore[arg-type]


def test_timeout_defaults_follow_huggingface_hub_variables(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("HF_HUB_ETAG_TIMEOUT", raising=False)
    monkeypatch.delenv("HF_HUB_DOWNLOAD_TIMEOUT", raising=False)
    assert HubTimeouts() == HubTimeouts(10.0, 60.0)
    monkeypatch.setenv("HF_HUB_ETAG_TIMEOUT", "2")
    monkeypatch.setenv("HF_HUB_DOWNLOAD_TIMEOUT", "5.5")
    assert HubTimeouts() == HubTimeouts(2.0, 5.5)
    monkeypatch.setenv("HF_HUB_DOWNLOAD_TIMEOUT", "soon")
    with pytest.raises(ValueError, match="HF_HUB_DOWNLOAD_TIMEOUT='soon'"):
        HubTimeouts()
