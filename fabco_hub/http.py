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

The toolkit is the one owner of retries: inside :func:`bounded`, huggingface_hub's own
(``http_backoff``'s five retries with waits of 1 s to 8 s, ``http_get``'s five resumes) are
switched off and their warning lines dropped, since wrapped in the toolkit's attempts they
multiplied the wait (three attempts of six requests each) and printed a line per request.
Each :func:`bounded` call also gets a wait budget, ``HubTimeouts.deadline``: the time it may
lose to failures (failed requests, the waits between retries) is charged to it, every request's
timeouts are capped at what is left, and once it is spent no further request is sent and the
step fails with its one line. Transfers that succeed are not charged, so a large pull that keeps
receiving bytes is never cut off by it.
"""

from __future__ import annotations

import contextlib
import inspect
import logging
import os
import re
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import httpx
from huggingface_hub import constants, file_download, set_client_factory, snapshot_download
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
DEADLINE_ENV = "FABCO_HUB_DEADLINE"
"""Environment variable with the default wait budget of a Hub call (s)."""


@dataclass(frozen=True)
class HubTimeouts:
    """Caps (s) on every Hub request: ``connect`` for the connection, ``read`` between bytes;
    and ``deadline``, the wait budget of one Hub call (``push_dataset``, ``pull_dataset``,
    ``push_model``, ``load_model``): the most time it may lose to failed requests and the
    waits between retries before it gives up.

    The defaults are read when an instance is made: huggingface_hub's own variables
    ``HF_HUB_ETAG_TIMEOUT`` (connect) and ``HF_HUB_DOWNLOAD_TIMEOUT`` (read) where set, else
    10 s and 60 s; ``deadline``: ``FABCO_HUB_DEADLINE`` where set, else
    ``DEFAULT_MAX_ATTEMPTS`` times the longer timeout (180 s with the defaults: the time three
    attempts take that each wait a full timeout).
    """

    connect: float = field(
        default_factory=lambda: _env_seconds("HF_HUB_ETAG_TIMEOUT", DEFAULT_CONNECT_TIMEOUT_S)
    )
    read: float = field(
        default_factory=lambda: _env_seconds("HF_HUB_DOWNLOAD_TIMEOUT", DEFAULT_READ_TIMEOUT_S)
    )
    deadline: float | None = None

    def __post_init__(self) -> None:
        for name in ("connect", "read"):
            _check_seconds(f"Hub {name} timeout", getattr(self, name))
        if self.deadline is None:
            derived = DEFAULT_MAX_ATTEMPTS * max(self.connect, self.read)
            object.__setattr__(self, "deadline", _env_seconds(DEADLINE_ENV, derived))
        _check_seconds("Hub deadline", self.deadline)

    @property
    def limit(self) -> float:
        """``deadline`` as a number (it is never ``None`` once the instance is made)."""
        return float(self.deadline)  # type: ignore[arg-type]

    @classmethod
    def of(cls, timeout: HubTimeouts | float | None) -> HubTimeouts:
        """``None``: the defaults; a number: that many seconds for both; or the timeouts given."""
        if timeout is None:
            return cls()
        if isinstance(timeout, HubTimeouts):
            return timeout
        return cls(connect=timeout, read=timeout)

    def __str__(self) -> str:
        return (
            f"timeouts {self.connect:g} s connect / {self.read:g} s read, "
            f"deadline {self.deadline:g} s"
        )


def _check_seconds(what: str, value: object) -> None:
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if not number or not 0 < value < float("inf"):  # type: ignore[operator]
        raise ValueError(f"{what} must be seconds > 0 (finite), got {value!r}")


class HubUnavailableError(RuntimeError):
    """A Hub step that still failed after its retries; the message names the endpoint."""


class _Budget:
    """The seconds a Hub call may still lose to failures (``HubTimeouts.deadline``)."""

    def __init__(self, total: float) -> None:
        self.total = total
        self._spent = 0.0
        self._lock = threading.Lock()

    def charge(self, seconds: float) -> None:
        with self._lock:
            self._spent += max(0.0, seconds)

    def left(self) -> float:
        with self._lock:
            return self.total - self._spent


class _DeadlineSpent(httpx.TimeoutException):
    """Raised instead of sending a request once the budget is spent. A timeout, so that
    huggingface_hub treats it as one (falls back to its cache) and :func:`retry` as transient."""


_lock = threading.Lock()
_installed = False
_depth = 0
# Outside bounded() requests keep the default caps and no budget applies.
_current = HubTimeouts(DEFAULT_CONNECT_TIMEOUT_S, DEFAULT_READ_TIMEOUT_S, DEFAULT_READ_TIMEOUT_S)
_budget = _Budget(float("inf"))

_HF_RETRY_KNOBS = tuple(
    (inspect.unwrap(function), knob)  # http_get is wrapped by a validator
    for function, knob in (
        (hf_http.http_backoff, "max_retries"),
        (hf_http.http_stream_backoff, "max_retries"),
        (file_download.http_get, "_nb_retries"),
    )
)
"""huggingface_hub's retry counts; every caller inside it takes the default, set to 0 inside
:func:`bounded` (the functions are shared objects, so this reaches every module using them)."""
_HF_RETRY_DEFAULTS = tuple(function.__kwdefaults__[knob] for function, knob in _HF_RETRY_KNOBS)
_HF_RETRY_LOGGERS = ("huggingface_hub.utils._http", "huggingface_hub.file_download")
_HF_RETRY_LINES = ("Retrying in", "Rate limited", "Error while downloading from", "'")


class _HfRetryLines(logging.Filter):
    """Drops huggingface_hub's per-request retry warnings (``'<error>' thrown while
    requesting GET <url>``, ``Retrying in 1s``): :func:`retry` reports the step in one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (
            record.levelno == logging.WARNING
            and isinstance(record.msg, str)
            and record.msg.startswith(_HF_RETRY_LINES)
        )


_hf_retry_filter = _HfRetryLines()


class _CappedTransport(httpx.BaseTransport):
    """An ``httpx.HTTPTransport`` that caps each request's timeouts at the current ones and at
    what is left of the budget, charges failed requests to it, and sends nothing once it is
    spent."""

    def __init__(self) -> None:
        self._inner = httpx.HTTPTransport()

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        caps, budget = _current, _budget
        left = budget.left()
        if left <= 0:
            raise _DeadlineSpent(f"the {budget.total:g} s Hub deadline is spent", request=request)
        asked = dict(request.extensions.get("timeout") or {})
        request.extensions["timeout"] = {
            "connect": _cap(asked.get("connect"), min(caps.connect, left)),
            "read": _cap(asked.get("read"), min(caps.read, left)),
            "write": _cap(asked.get("write"), min(caps.read, left)),
            "pool": _cap(asked.get("pool"), min(caps.connect, left)),
        }
        start = time.monotonic()
        try:
            response = self._inner.handle_request(request)
        except httpx.TransportError:
            budget.charge(time.monotonic() - start)
            raise
        if response.status_code >= 500:
            budget.charge(time.monotonic() - start)
        assert isinstance(response.stream, httpx.SyncByteStream)
        response.stream = _ChargedStream(response.stream, budget)
        return response

    def close(self) -> None:
        self._inner.close()


class _ChargedStream(httpx.SyncByteStream):
    """A response body whose failed reads (a server that stalls mid-body) are charged."""

    def __init__(self, inner: httpx.SyncByteStream, budget: _Budget) -> None:
        self._inner = inner
        self._budget = budget

    def __iter__(self) -> Iterator[bytes]:
        chunks = iter(self._inner)
        while True:
            start = time.monotonic()
            try:
                chunk = next(chunks)
            except StopIteration:
                return
            except httpx.TransportError:
                self._budget.charge(time.monotonic() - start)
                raise
            yield chunk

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
    """Cap every Hub request made inside at ``timeout`` (see :meth:`HubTimeouts.of`), give the
    calls inside one wait budget of ``timeout.deadline`` and switch huggingface_hub's own
    retries off (see the module's docstring)."""
    global _installed, _current, _budget, _depth
    timeouts = HubTimeouts.of(timeout)
    with _lock:
        if not _installed:
            set_client_factory(_client_factory)
            _installed = True
        if _depth == 0:
            _hf_retries(off=True)
        _depth += 1
        previous = _current, _budget
        _current, _budget = timeouts, _Budget(timeouts.limit)
    try:
        yield timeouts
    finally:
        with _lock:
            _current, _budget = previous
            _depth -= 1
            if _depth == 0:
                _hf_retries(off=False)


def _hf_retries(*, off: bool) -> None:
    """Switch huggingface_hub's retries and their warning lines off, or back on."""
    for (function, knob), default in zip(_HF_RETRY_KNOBS, _HF_RETRY_DEFAULTS, strict=True):
        function.__kwdefaults__[knob] = 0 if off else default
    for name in _HF_RETRY_LOGGERS:
        hf_logger = logging.getLogger(name)
        if off:
            hf_logger.addFilter(_hf_retry_filter)
        else:
            hf_logger.removeFilter(_hf_retry_filter)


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
    """Run ``step``, retrying transient failures (after 0.5 s, 1 s, …) up to ``max_attempts``
    and while the wait budget of the enclosing :func:`bounded` lasts.

    Raises ``error`` with one line: the step, the endpoint, the attempts and timeouts (and that
    the deadline was spent, when it ended the retries), the last failure and ``consequence``.
    Other exceptions propagate unchanged.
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
            budget = _budget
            delay = RETRY_DELAY_S * 2 ** (attempt - 1)
            spent = attempt < max_attempts and budget.left() <= delay
            if attempt >= max_attempts or spent:
                reason = " ".join(f"{type(err).__name__}: {err}".split())
                limit = " spent" if spent else ""
                raise error(
                    f"could not {what} at {endpoint_of(endpoint)} after {attempt} "
                    f"attempt(s) ({timeouts}{limit}): {reason}; {consequence}"
                ) from err
            logger.info(
                "%s at %s failed (%s), retrying (%d/%d)",
                what,
                endpoint_of(endpoint),
                type(err).__name__,
                attempt,
                max_attempts,
            )
            budget.charge(delay)
            time.sleep(delay)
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
