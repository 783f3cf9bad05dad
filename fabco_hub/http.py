"""Bounded Hub calls: connect/read timeouts on every request and retries that end in one line.

``huggingface_hub`` 1.x sends everything through one shared ``httpx.Client`` built by a
factory (``huggingface_hub.set_client_factory``). Its default client has no timeout, and many
of its calls pass ``timeout=None`` explicitly (``HfApi.repo_info``, ``create_repo``,
``create_commit``, …), so a server that accepts the connection and never answers hangs them
forever. :func:`bounded` installs, once per process, a client whose transport caps every
request's connect and read timeouts (an explicit, shorter timeout of huggingface_hub's own,
such as ``HF_HUB_ETAG_TIMEOUT``, is kept), and sets the caps for the calls made inside it.

:func:`retry` runs one Hub step with bounded retries and exponential backoff on transient
failures (connection errors, timeouts, HTTP 5xx; huggingface_hub's "cannot reach the Hub and
nothing cached" error when its cause is one of those) and then raises :class:`HubUnavailableError`
with a one-line message that names the endpoint, the step and what was left behind;
:func:`retrying_snapshot` is ``snapshot_download`` run that way.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import httpx
from huggingface_hub import constants, set_client_factory, snapshot_download
from huggingface_hub.errors import HfHubHTTPError, LocalEntryNotFoundError
from huggingface_hub.utils import _http as hf_http

logger = logging.getLogger(__name__)

DEFAULT_CONNECT_TIMEOUT_S = 10.0
"""Longest wait for a TCP (and TLS) connection to the Hub; ``HF_HUB_ETAG_TIMEOUT`` overrides."""
DEFAULT_READ_TIMEOUT_S = 60.0
"""Longest wait for the next byte of an answer (a commit of many files can take a while);
``HF_HUB_DOWNLOAD_TIMEOUT`` overrides."""


def _env_seconds(name: str, default: float) -> float:
    raw = os.environ.get(name)
    if raw is None or not raw.strip():
        return default
    try:
        return float(raw)
    except ValueError:
        raise ValueError(f"{name}={raw!r} is not a number of seconds") from None


DEFAULT_MAX_ATTEMPTS = 3
RETRY_DELAY_S = 0.5
"""Wait before the first retry (s); it doubles with each further retry."""


@dataclass(frozen=True)
class HubTimeouts:
    """Caps (s) on every Hub request: ``connect`` for the connection, ``read`` between bytes.

    The defaults are read when an instance is made: huggingface_hub's own variables
    ``HF_HUB_ETAG_TIMEOUT`` (connect) and ``HF_HUB_DOWNLOAD_TIMEOUT`` (read) where set, else
    10 s and 60 s.
    """

    connect: float = field(
        default_factory=lambda: _env_seconds("HF_HUB_ETAG_TIMEOUT", DEFAULT_CONNECT_TIMEOUT_S)
    )
    read: float = field(
        default_factory=lambda: _env_seconds("HF_HUB_DOWNLOAD_TIMEOUT", DEFAULT_READ_TIMEOUT_S)
    )

    def __post_init__(self) -> None:
        for name in ("connect", "read"):
            value = getattr(self, name)
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not number or not 0 < value < float("inf"):
                raise ValueError(f"Hub {name} timeout must be seconds > 0 (finite), got {value!r}")

    @classmethod
    def of(cls, timeout: HubTimeouts | float | None) -> HubTimeouts:
        """``None``: the defaults; a number: that many seconds for both; or the timeouts given."""
        if timeout is None:
            return cls()
        if isinstance(timeout, HubTimeouts):
            return timeout
        return cls(connect=timeout, read=timeout)

    def __str__(self) -> str:
        return f"timeouts {self.connect:g} s connect / {self.read:g} s read"


class HubUnavailableError(RuntimeError):
    """A Hub step that still failed after its retries; the message names the endpoint."""


_lock = threading.Lock()
_installed = False
_current = HubTimeouts(DEFAULT_CONNECT_TIMEOUT_S, DEFAULT_READ_TIMEOUT_S)


class _CappedTransport(httpx.BaseTransport):
    """An ``httpx.HTTPTransport`` that caps each request's timeouts at the current ones."""

    def __init__(self) -> None:
        self._inner = httpx.HTTPTransport()

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        caps = _current
        asked = dict(request.extensions.get("timeout") or {})
        request.extensions["timeout"] = {
            "connect": _cap(asked.get("connect"), caps.connect),
            "read": _cap(asked.get("read"), caps.read),
            "write": _cap(asked.get("write"), caps.read),
            "pool": _cap(asked.get("pool"), caps.connect),
        }
        return self._inner.handle_request(request)

    def close(self) -> None:
        self._inner.close()


def _cap(asked: float | None, cap: float) -> float:
    return cap if asked is None else min(asked, cap)


def _client_factory() -> httpx.Client:
    """huggingface_hub's default client (its hooks, redirects) on the capped transport."""
    default = hf_http.default_client_factory()
    client = httpx.Client(
        event_hooks=default.event_hooks,
        follow_redirects=default.follow_redirects,
        headers=default.headers,
        transport=_CappedTransport(),
    )
    default.close()
    return client


@contextlib.contextmanager
def bounded(timeout: HubTimeouts | float | None = None) -> Iterator[HubTimeouts]:
    """Cap every Hub request made inside at ``timeout`` (see :meth:`HubTimeouts.of`)."""
    global _installed, _current
    timeouts = HubTimeouts.of(timeout)
    with _lock:
        if not _installed:
            set_client_factory(_client_factory)
            _installed = True
        previous, _current = _current, timeouts
    try:
        yield timeouts
    finally:
        _current = previous


def endpoint_of(endpoint: str | None) -> str:
    """The endpoint a call with ``endpoint`` talks to (huggingface_hub's when ``None``)."""
    return (endpoint or constants.ENDPOINT).rstrip("/")


def is_transient(err: BaseException) -> bool:
    """Connection-level failures, timeouts and HTTP 5xx; 4xx answers are not transient."""
    if isinstance(err, httpx.TransportError):
        return True
    if isinstance(err, HfHubHTTPError):
        return err.response is not None and err.response.status_code >= 500
    if isinstance(err, LocalEntryNotFoundError):
        cause = err.__cause__ or err.__context__
        return cause is not None and is_transient(cause)
    return False


def retry[T](
    step: Callable[[], T],
    what: str,
    *,
    endpoint: str | None,
    timeouts: HubTimeouts,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    consequence: str = "nothing was changed",
    error: type[HubUnavailableError] = HubUnavailableError,
) -> T:
    """Run ``step``, retrying transient failures (after 0.5 s, 1 s, …) up to ``max_attempts``.

    Raises ``error`` with one line: the step, the endpoint, the attempts and timeouts, the last
    failure and ``consequence``. Other exceptions propagate unchanged.
    """
    if max_attempts < 1:
        raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
    attempt = 1
    while True:
        try:
            return step()
        except (httpx.TransportError, HfHubHTTPError, LocalEntryNotFoundError) as err:
            if not is_transient(err):
                raise
            if attempt >= max_attempts:
                reason = " ".join(f"{type(err).__name__}: {err}".split())
                raise error(
                    f"could not {what} at {endpoint_of(endpoint)} after {max_attempts} "
                    f"attempt(s) ({timeouts}): {reason}; {consequence}"
                ) from err
            logger.warning(
                "%s at %s failed (%s), retrying (%d/%d)",
                what,
                endpoint_of(endpoint),
                type(err).__name__,
                attempt,
                max_attempts,
            )
            time.sleep(RETRY_DELAY_S * 2 ** (attempt - 1))
            attempt += 1


def retrying_snapshot(
    repo_id: str,
    what: str,
    *,
    endpoint: str | None,
    timeouts: HubTimeouts,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    consequence: str = "nothing was changed",
    **download: Any,
) -> str:
    """``snapshot_download(repo_id, endpoint=endpoint, **download)`` through :func:`retry`,
    with ``etag_timeout`` at the read timeout; returns the snapshot folder's path."""
    return retry(
        lambda: snapshot_download(
            repo_id, endpoint=endpoint, etag_timeout=timeouts.read, **download
        ),
        what,
        endpoint=endpoint,
        timeouts=timeouts,
        max_attempts=max_attempts,
        consequence=consequence,
    )


_SHA_RE = re.compile(r"^[0-9a-f]{40}$")


_BAD_REF_CHARS = re.compile(r"[\x00-\x20\x7f~^:?*\[\\]")


def validate_revision(revision: str) -> None:
    """Raise ``ValueError`` unless ``revision`` is a 40-hex commit sha or a valid git ref name.

    Ref names follow ``git check-ref-format``: no spaces, control characters, ``~^:?*[\\``,
    ``..``, ``@{`` or ``//``; no leading ``/``, ``-`` or ``.``; no trailing ``/``, ``.`` or
    ``.lock``; at most 255 characters.
    """
    if not isinstance(revision, str) or not revision:
        raise ValueError(f"invalid revision {revision!r}: expected a non-empty string")
    if _SHA_RE.match(revision):
        return
    if (
        len(revision) > 255
        or _BAD_REF_CHARS.search(revision)
        or ".." in revision
        or "@{" in revision
        or revision == "@"
        or revision.startswith("-")
        or revision.endswith(".lock")
        or any(not c or c.startswith(".") or c.endswith(".") for c in revision.split("/"))
    ):
        raise ValueError(
            f"invalid revision {revision!r}: expected a branch, a tag or a 40-hex commit sha"
        )
