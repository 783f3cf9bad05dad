"""A small Hugging Face Hub-compatible HTTP server for push/pull tests without the internet.

The real ``huggingface_hub`` client talks to it (pass ``endpoint=server.url`` or set
``HF_ENDPOINT`` before the client is imported, e.g. in a subprocess). It serves model and
dataset repositories with the endpoints that client uses for them: repo
create/delete/info, preupload (every file ``"regular"``, so no LFS/Xet), NDJSON commits,
YAML validation, refs/branches/tags, tree and paths-info listings, and ``resolve`` downloads.

Storage is git-like, on disk under the fixture's ``tmp_path``: every commit is a complete
snapshot directory ``commits/<40-hex sha>/`` (unchanged files hard-linked to the parent's),
and ``repo.json`` maps branches and tags to shas. A commit becomes visible only after its
whole NDJSON body was received and parsed, its snapshot built and renamed into place, and
``repo.json`` atomically replaced — a dropped connection never leaves a half-written remote.
``HubServer.drop_next_commits(n)`` makes the next ``n`` commit requests close their
connection after reading part of the body, to test retries and error reporting;
``HubServer.serve_unsafe_names(files)`` makes it behave like a malicious Hub that lists and
serves files whose names no honest Hub allows (``../x``, ``/abs/x``).

Use in a test module::

    from support.hub_server import HubServer, hub_server_fixture  # noqa: F401  (the fixture)

    def test_x(hub_server: HubServer): ...

(``tests/`` is on ``sys.path`` under pytest; ``import tests.hub_server`` does not work because
``draccus``, a lerobot dependency, installs a top-level package named ``tests``.)
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import re
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

import pytest
import yaml

REPO_TYPES = {"models": "model", "datasets": "dataset"}
GITATTRIBUTES = b"*.parquet filter=lfs diff=lfs merge=lfs -text\n"
_SHA_RE = re.compile(r"^[0-9a-f]{40}$")


class HubError(Exception):
    """An error answer: HTTP status, message, ``X-Error-Code`` (e.g. ``RepoNotFound``), extras."""

    def __init__(
        self, status: int, message: str, code: str | None = None, extra: dict | None = None
    ) -> None:
        super().__init__(message)
        self.status = status
        self.code = code
        self.message = message
        self.extra = extra or {}


def git_blob_oid(content: bytes) -> str:
    """The git blob sha1 of ``content`` (what the Hub reports as a regular file's oid)."""
    return hashlib.sha1(b"blob %d\0" % len(content) + content).hexdigest()


def _safe_path(path: str) -> str:
    parts = path.split("/")
    if not path or path.startswith("/") or any(p in ("", ".", "..") for p in parts):
        raise HubError(400, f"invalid path in repo: {path!r}")
    return path


class Repo:
    """One repository on disk: ``repo.json`` (private flag, refs) and ``commits/<sha>/``."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        self.meta_path = directory / "repo.json"

    @property
    def exists(self) -> bool:
        return self.meta_path.is_file()

    def meta(self) -> dict:
        return json.loads(self.meta_path.read_text())

    def write_meta(self, meta: dict) -> None:
        tmp = self.meta_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(meta, indent=1))
        os.replace(tmp, self.meta_path)

    def resolve(self, revision: str) -> str | None:
        """Commit sha of a branch, tag, ``refs/heads/…``, ``refs/tags/…`` or sha; else None."""
        refs = self.meta()
        for prefix, kind in (("refs/heads/", "branches"), ("refs/tags/", "tags")):
            if revision.startswith(prefix):
                return refs[kind].get(revision.removeprefix(prefix))
        if revision in refs["branches"]:
            return refs["branches"][revision]
        if revision in refs["tags"]:
            return refs["tags"][revision]
        if _SHA_RE.match(revision) and (self.dir / "commits" / revision).is_dir():
            return revision
        return None

    def snapshot(self, sha: str) -> Path:
        return self.dir / "commits" / sha

    def files(self, sha: str) -> dict[str, Path]:
        """Files of a commit: ``{path in repo: path on disk}``."""
        snap = self.snapshot(sha)
        return {p.relative_to(snap).as_posix(): p for p in sorted(snap.rglob("*")) if p.is_file()}


class HubServer:
    """The server and its storage; start/stop it by its own handle (``start()``/``stop()``)."""

    def __init__(self, storage: Path) -> None:
        self.storage = storage
        self.lock = threading.Lock()
        self.requests: list[tuple[str, str]] = []
        self.commit_attempts = 0
        self._drops_left = 0
        self.unsafe: dict[str, bytes] = {}
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
        self._httpd.daemon_threads = True
        self._httpd.hub = self  # type: ignore[attr-defined]
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )
        host, port = self._httpd.server_address[:2]
        self.url = f"http://{host}:{port}"

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=10)

    def drop_next_commits(self, n: int) -> None:
        """Close the connection of the next ``n`` commit requests halfway through the body."""
        with self.lock:
            self._drops_left = n

    def serve_unsafe_names(self, files: dict[str, bytes]) -> None:
        """List ``files`` (names as given, unchecked) in every repo's info and tree, and serve
        them from ``resolve``: what a malicious server could send a client."""
        with self.lock:
            self.unsafe = dict(files)

    def _take_drop(self) -> bool:
        with self.lock:
            self.commit_attempts += 1
            if self._drops_left > 0:
                self._drops_left -= 1
                return True
            return False

    def repo(self, repo_type: str, repo_id: str) -> Repo:
        """The repository ``repo_id`` of ``repo_type`` ("model" or "dataset")."""
        return Repo(self.storage / f"{repo_type}s" / repo_id)

    def head(self, repo_type: str, repo_id: str, revision: str = "main") -> str | None:
        """The sha ``revision`` points to, or None."""
        repo = self.repo(repo_type, repo_id)
        return repo.resolve(revision) if repo.exists else None

    def snapshot_bytes(self, repo_type: str, repo_id: str, revision: str = "main") -> dict:
        """The visible content at ``revision``: ``{path: bytes}``."""
        repo = self.repo(repo_type, repo_id)
        sha = repo.resolve(revision)
        assert sha is not None, f"{repo_id}@{revision} does not exist"
        return {path: p.read_bytes() for path, p in repo.files(sha).items()}

    # ---- repository operations (called from request handlers) ----

    def repo_url(self, repo_type: str, repo_id: str) -> str:
        prefix = "" if repo_type == "model" else f"{repo_type}s/"
        return f"{self.url}/{prefix}{repo_id}"

    def create_repo(self, repo_type: str, repo_id: str, private: bool) -> None:
        repo = self.repo(repo_type, repo_id)
        with self.lock:
            if repo.exists:
                url = self.repo_url(repo_type, repo_id)
                raise HubError(409, "You already created this repo", extra={"url": url})
            repo.dir.mkdir(parents=True)
            sha = self._build_commit(repo, None, {".gitattributes": GITATTRIBUTES}, [], "initial")
            repo.write_meta(
                {
                    "private": private,
                    "branches": {"main": sha},
                    "tags": {},
                    "log": {sha: {"parent": None, "title": "initial commit"}},
                }
            )

    def delete_repo(self, repo_type: str, repo_id: str) -> None:
        repo = self._existing(repo_type, repo_id)
        with self.lock:
            shutil.rmtree(repo.dir)

    def _existing(self, repo_type: str, repo_id: str) -> Repo:
        repo = self.repo(repo_type, repo_id)
        if not repo.exists:
            raise HubError(404, f"Repository {repo_id} not found", "RepoNotFound")
        return repo

    def _resolve(self, repo: Repo, revision: str) -> str:
        sha = repo.resolve(revision)
        if sha is None:
            raise HubError(404, f"Invalid rev id: {revision}", "RevisionNotFound")
        return sha

    def _build_commit(
        self,
        repo: Repo,
        parent: str | None,
        additions: dict[str, bytes],
        deletions: list[tuple[str, bool]],
        message: str,
    ) -> str:
        """Build a snapshot in a temporary folder, then rename it into place; returns its sha."""
        tmp = repo.dir / f"tmp-{threading.get_ident()}-{time.monotonic_ns()}"
        try:
            if parent is None:
                tmp.mkdir(parents=True)
            else:
                shutil.copytree(repo.snapshot(parent), tmp, copy_function=os.link)
            for path, is_folder in deletions:
                target = tmp / path
                if is_folder and target.is_dir():
                    shutil.rmtree(target)
                elif not is_folder and target.is_file():
                    target.unlink()
                else:
                    message = f"A file with this name doesn't exist: {path}"
                    raise HubError(404, message, "EntryNotFound")
            for path, content in additions.items():
                target = tmp / path
                target.parent.mkdir(parents=True, exist_ok=True)
                target.unlink(missing_ok=True)  # never write through a hard link into the parent
                target.write_bytes(content)
            tree = sorted(
                (p.relative_to(tmp).as_posix(), git_blob_oid(p.read_bytes()))
                for p in tmp.rglob("*")
                if p.is_file()
            )
            digest = hashlib.sha1(
                json.dumps([parent, message, time.time_ns(), tree]).encode()
            ).hexdigest()
            repo.snapshot(digest).parent.mkdir(exist_ok=True)
            os.rename(tmp, repo.snapshot(digest))
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return digest

    def commit(self, repo_type: str, repo_id: str, revision: str, body: bytes) -> str:
        """Apply an NDJSON commit body to branch ``revision``; returns the new commit sha."""
        repo = self._existing(repo_type, repo_id)
        try:
            lines = [json.loads(line) for line in body.splitlines() if line.strip()]
        except json.JSONDecodeError as err:
            raise HubError(400, f"malformed NDJSON commit body: {err}") from err
        if not lines or lines[0].get("key") != "header":
            raise HubError(400, "the first NDJSON line must be the commit header")
        header = lines[0]["value"]
        additions: dict[str, bytes] = {}
        deletions: list[tuple[str, bool]] = []
        for line in lines[1:]:
            key, value = line["key"], line["value"]
            path = _safe_path(
                value["path"].rstrip("/") if key == "deletedFolder" else value["path"]
            )
            if key == "file":
                if value.get("encoding") != "base64":
                    raise HubError(400, f"unsupported encoding for {path}")
                additions[path] = base64.b64decode(value["content"])
            elif key in ("deletedFile", "deletedFolder"):
                deletions.append((path, key == "deletedFolder"))
            else:
                raise HubError(400, f"unsupported commit operation {key!r} (only regular files)")
        with self.lock:
            meta = repo.meta()
            if revision not in meta["branches"]:
                raise HubError(
                    404, f"Invalid rev id: {revision} is not a branch", "RevisionNotFound"
                )
            parent = meta["branches"][revision]
            expected = header.get("parentCommit")
            if expected is not None and not parent.startswith(expected):
                raise HubError(412, f"parent commit {expected} is not the head {parent}")
            message = header.get("summary") or "commit"
            sha = self._build_commit(repo, parent, additions, deletions, message)
            meta["branches"][revision] = sha
            meta["log"][sha] = {"parent": parent, "title": message}
            repo.write_meta(meta)
        return sha

    def set_ref(self, repo: Repo, kind: str, name: str, target: str | None) -> None:
        """Create (``target`` a revision) or delete (``target`` None) a branch or tag."""
        with self.lock:
            meta = repo.meta()
            if target is None:
                if name not in meta[kind]:
                    raise HubError(404, f"{name} not found", "RevisionNotFound")
                del meta[kind][name]
            else:
                if name in meta[kind]:
                    raise HubError(409, f"{name} already exists")
                meta[kind][name] = self._resolve(repo, target)
            repo.write_meta(meta)


def _entries(repo: Repo, sha: str, under: str, recursive: bool) -> list[dict]:
    """Tree entries (files and folders) below ``under`` ("" = the root)."""
    snap = repo.snapshot(sha)
    base = snap / under if under else snap
    if not base.is_dir():
        raise HubError(404, f"{under} does not exist", "EntryNotFound")
    paths = sorted(base.rglob("*") if recursive else base.iterdir())
    return [_entry(snap, p) for p in paths]


def _iso_mtime(path: Path) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S.000Z", time.gmtime(path.stat().st_mtime))


def _entry(snap: Path, path: Path) -> dict:
    rel = path.relative_to(snap).as_posix()
    if path.is_dir():
        return {"type": "directory", "path": rel, "oid": hashlib.sha1(rel.encode()).hexdigest()}
    content = path.read_bytes()
    return {"type": "file", "path": rel, "size": len(content), "oid": git_blob_oid(content)}


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    server_version = "FabcoTestHub/1"

    @property
    def hub(self) -> HubServer:
        return self.server.hub  # type: ignore[attr-defined]

    def log_message(self, format: str, *args: object) -> None:
        """Quiet: requests are recorded in ``HubServer.requests`` instead."""

    # ---- plumbing ----

    def _body(self) -> bytes:
        length = int(self.headers.get("Content-Length") or 0)
        return self.rfile.read(length) if length else b""

    def _send(
        self,
        status: int,
        payload: object = None,
        headers: dict | None = None,
        raw: bytes | None = None,
    ) -> None:
        body = raw if raw is not None else json.dumps(payload).encode()
        self.send_response(status)
        self.send_header(
            "Content-Type", "application/json" if raw is None else "application/octet-stream"
        )
        self.send_header("Content-Length", str(len(body)))
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _dispatch(self) -> None:
        url = urlsplit(self.path)
        self.hub.requests.append((self.command, url.path))
        segments = url.path.strip("/").split("/")
        try:
            self._route([unquote(s) for s in segments], parse_qs(url.query))
        except HubError as err:
            self._error(err.status, err.message, err.code, err.extra)
        except Exception as err:  # a server bug: answer 500 rather than drop the connection
            self._error(500, repr(err), None, {})

    def _error(self, status: int, message: str, code: str | None, extra: dict) -> None:
        """Answer an error and close the connection (the request body may be unread)."""
        headers = {
            "X-Error-Message": " ".join(message.split()).encode("ascii", "replace").decode(),
            "Connection": "close",
        }
        if code:
            headers["X-Error-Code"] = code
        self.close_connection = True
        self._send(status, {"error": message, **extra}, headers)

    do_GET = do_POST = do_DELETE = do_HEAD = do_PUT = _dispatch

    def _route(self, seg: list[str], query: dict[str, list[str]]) -> None:
        method = self.command
        if seg[:2] == ["api", "validate-yaml"] and method == "POST":
            return self._validate_yaml()
        if seg[:2] == ["api", "repos"] and len(seg) == 3 and method in ("POST", "DELETE"):
            return self._repos(seg[2])
        if len(seg) >= 4 and seg[0] == "api" and seg[1] in REPO_TYPES:
            return self._api(REPO_TYPES[seg[1]], f"{seg[2]}/{seg[3]}", seg[4:], query)
        if len(seg) >= 6 and seg[0] == "datasets" and seg[3] == "resolve":
            return self._resolve_file("dataset", f"{seg[1]}/{seg[2]}", seg[4], seg[5:])
        if len(seg) >= 5 and seg[2] == "resolve":
            return self._resolve_file("model", f"{seg[0]}/{seg[1]}", seg[3], seg[4:])
        raise HubError(404, f"no route for {method} {self.path}")

    # ---- endpoints ----

    def _validate_yaml(self) -> None:
        content = json.loads(self._body())["content"]
        if content.startswith("---"):
            front, sep, _ = content[3:].partition("\n---")
            if not sep:
                raise HubError(400, "README.md: unterminated YAML metadata block")
            try:
                metadata = yaml.safe_load(front)
            except yaml.YAMLError as err:
                raise HubError(400, f"README.md: invalid YAML metadata: {err}") from err
            if metadata is not None and not isinstance(metadata, dict):
                raise HubError(400, "README.md: YAML metadata must be a mapping")
        self._send(200, {"errors": [], "warnings": []})

    def _repos(self, action: str) -> None:
        payload = json.loads(self._body() or b"{}")
        repo_type = payload.get("type") or "model"
        repo_id = (
            f"{payload['organization']}/{payload['name']}"
            if payload.get("organization")
            else payload["name"]
        )
        if "/" not in repo_id:
            raise HubError(400, "repo id must be namespace/name on this server")
        if action == "create" and self.command == "POST":
            private = payload.get("private") or payload.get("visibility") == "private"
            self.hub.create_repo(repo_type, repo_id, bool(private))
            return self._send(200, {"url": self.hub.repo_url(repo_type, repo_id), "name": repo_id})
        if action == "delete" and self.command == "DELETE":
            self.hub.delete_repo(repo_type, repo_id)
            return self._send(200, {})
        raise HubError(404, f"no route for {self.command} /api/repos/{action}")

    def _api(self, repo_type: str, repo_id: str, rest: list[str], query: dict) -> None:
        hub = self.hub
        repo = hub._existing(repo_type, repo_id)
        method = self.command
        action = rest[0] if rest else "revision"
        revision = rest[1] if len(rest) > 1 else "main"
        if action == "revision" and method == "GET" and len(rest) <= 2:
            return self._info(repo, repo_id, hub._resolve(repo, revision))
        if action == "preupload" and method == "POST":
            return self._preupload(repo, hub._resolve(repo, revision))
        if action == "commit" and method == "POST":
            if query.get("create_pr"):
                raise HubError(400, "pull requests are not supported by this test server")
            return self._commit(repo_type, repo_id, revision)
        if action == "refs" and method == "GET":
            return self._refs(repo)
        if action in ("branch", "tag") and len(rest) == 2:
            kind = "branches" if action == "branch" else "tags"
            if method == "DELETE":
                hub.set_ref(repo, kind, rest[1], None)
                return self._send(200, {})
            if method == "POST":
                payload = json.loads(self._body() or b"{}")
                if action == "branch":
                    hub.set_ref(repo, kind, rest[1], payload.get("startingPoint") or "main")
                else:
                    hub.set_ref(repo, kind, payload["tag"], rest[1])
                return self._send(200, {})
        if action == "tree" and method == "GET":
            recursive = query.get("recursive", ["false"])[0].lower() in ("1", "true")
            sha = hub._resolve(repo, revision)
            unsafe = [
                {"type": "file", "path": name, "size": len(data), "oid": git_blob_oid(data)}
                for name, data in hub.unsafe.items()
            ]
            return self._send(200, _entries(repo, sha, "/".join(rest[2:]), recursive) + unsafe)
        if action == "paths-info" and method == "POST":
            return self._paths_info(repo, hub._resolve(repo, revision))
        if action == "commits" and method == "GET":
            return self._commits(repo, hub._resolve(repo, revision))
        raise HubError(404, f"no route for {method} {self.path}")

    def _info(self, repo: Repo, repo_id: str, sha: str) -> None:
        files = repo.files(sha)
        siblings = [{"rfilename": path, "size": p.stat().st_size} for path, p in files.items()]
        siblings += [
            {"rfilename": name, "size": len(data)} for name, data in self.hub.unsafe.items()
        ]
        self._send(
            200,
            {
                "id": repo_id,
                "sha": sha,
                "private": repo.meta()["private"],
                "siblings": siblings,
                "lastModified": _iso_mtime(repo.snapshot(sha)),
                "tags": [],
            },
        )

    def _preupload(self, repo: Repo, sha: str) -> None:
        files = repo.files(sha)
        answer = []
        for item in json.loads(self._body())["files"]:
            existing = files.get(item["path"])
            oid = git_blob_oid(existing.read_bytes()) if existing is not None else None
            answer.append(
                {"path": item["path"], "uploadMode": "regular", "shouldIgnore": False, "oid": oid}
            )
        self._send(200, {"files": answer})

    def _commit(self, repo_type: str, repo_id: str, revision: str) -> None:
        length = int(self.headers.get("Content-Length") or 0)
        if self.hub._take_drop():
            self.rfile.read(length // 2)
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        sha = self.hub.commit(repo_type, repo_id, revision, self.rfile.read(length))
        self._send(
            200,
            {
                "commitUrl": f"{self.hub.repo_url(repo_type, repo_id)}/commit/{sha}",
                "commitOid": sha,
                "pullRequestUrl": None,
            },
        )

    def _refs(self, repo: Repo) -> None:
        meta = repo.meta()

        def refs(kind: str, prefix: str) -> list[dict]:
            return [
                {"name": n, "ref": f"{prefix}{n}", "targetCommit": s}
                for n, s in sorted(meta[kind].items())
            ]

        self._send(
            200,
            {
                "branches": refs("branches", "refs/heads/"),
                "tags": refs("tags", "refs/tags/"),
                "converts": [],
                "pullRequests": [],
            },
        )

    def _paths_info(self, repo: Repo, sha: str) -> None:
        form = parse_qs(self._body().decode())
        snap = repo.snapshot(sha)
        paths = [_safe_path(p) for p in form.get("paths", [])]
        entries = [_entry(snap, snap / p) for p in paths if (snap / p).exists()]
        self._send(200, entries)

    def _commits(self, repo: Repo, sha: str) -> None:
        log = repo.meta()["log"]
        history = []
        current: str | None = sha
        while current is not None:
            entry = log[current]
            date = _iso_mtime(repo.snapshot(current))
            history.append(
                {"id": current, "title": entry["title"], "message": "", "authors": [], "date": date}
            )
            current = entry["parent"]
        self._send(200, history)

    def _resolve_file(self, repo_type: str, repo_id: str, revision: str, path: list[str]) -> None:
        if self.command not in ("GET", "HEAD"):
            raise HubError(405, "resolve is read-only")
        hub = self.hub
        repo = hub._existing(repo_type, repo_id)
        sha = hub._resolve(repo, revision)
        name = "/".join(path)
        for unsafe, data in hub.unsafe.items():
            if name == unsafe or name.endswith(unsafe.lstrip("/").split("/")[-1]):
                headers = {"X-Repo-Commit": sha, "ETag": f'"{git_blob_oid(data)}"'}
                return self._send(200, headers=headers, raw=data)
        target = repo.snapshot(sha) / _safe_path(name)
        if not target.is_file():
            raise HubError(404, f"{'/'.join(path)} not found at {revision}", "EntryNotFound")
        content = target.read_bytes()
        headers = {"X-Repo-Commit": sha, "ETag": f'"{git_blob_oid(content)}"'}
        self._send(200, headers=headers, raw=content)


@pytest.fixture(name="hub_server")
def hub_server_fixture(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[HubServer]:
    """A running local Hub, with ``HF_ENDPOINT``/``HF_HOME``/``HF_LEROBOT_HOME`` pointing at it.

    The environment matters for subprocesses and call-time lookups; ``huggingface_hub`` reads
    ``HF_ENDPOINT``, ``HF_HOME`` and ``HF_HUB_OFFLINE`` when it is imported, so in-process calls
    must pass ``endpoint=server.url`` (and a ``cache_dir`` under ``tmp_path / "hf_home"``).
    """
    server = HubServer(tmp_path / "hub_storage")
    monkeypatch.setenv("HF_ENDPOINT", server.url)
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf_home"))
    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "lerobot_home"))
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("HF_TOKEN", raising=False)
    server.start()
    try:
        yield server
    finally:
        server.stop()
