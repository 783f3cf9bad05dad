"""Do the commands that talk to a Hub keep their wait budget when the Hub does not answer?

Each command runs as a user runs it (a subprocess: its own interpreter, the console script or
``train.py`` / ``eval.py``) against two Hubs that fail in the two ways a network does:

- **refused**: a local port nobody listens on (the connection is refused at once);
- **silent**: a local server that accepts every connection and never answers.

With huggingface_hub's timeouts set (``HF_HUB_ETAG_TIMEOUT`` / ``HF_HUB_DOWNLOAD_TIMEOUT``,
``--timeout`` s) and the toolkit's wait budget (``FABCO_HUB_DEADLINE``, ``--deadline`` s), it
records each command's wall time (s, process start and exit included), exit status, the number
of lines it wrote on stderr, when its last line (the one-line error) came (``error_after_s``,
from the process start) and the time it waited on the Hub (``hub_wait_s``): against the silent
server, from the first connection the server accepted to that line; against the refused port
(where nothing can be seen), ``error_after_s`` less the command's start-up (the same
interpreter importing the command's modules, best of three in the same run). The
budget holds where ``hub_wait_s <= deadline``. The same Hub calls are also timed inside this
process (``in_process``: ``pull_dataset``, ``download_dataset_files``, ``load_model``,
``push_model``), where no start-up or exit is counted. Printed and written as JSON
(``--output``).

    python benchmarks/hub_deadline.py --output results/hub_deadline.json
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from fabco_pipelines.provenance import REPO, write_results

BIN = Path(sys.executable).parent
DATASET = "someone/demos"
POLICY = "someone/policy"


class SilentServer:
    """Accepts TCP connections on 127.0.0.1 and never sends a byte."""

    def __init__(self) -> None:
        self._sock = socket.create_server(("127.0.0.1", 0))
        self._held: list[socket.socket] = []
        self.first_connection: float | None = None
        """``time.perf_counter()`` when the first connection since :meth:`reset` came."""
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self._sock.getsockname()[1]}"

    def _accept(self) -> None:
        while True:
            try:
                connection, _ = self._sock.accept()
            except OSError:
                return
            if self.first_connection is None:
                self.first_connection = time.perf_counter()
            self._held.append(connection)

    def reset(self) -> None:
        self.first_connection = None

    def close(self) -> None:
        self._sock.close()
        for connection in self._held:
            connection.close()


def refused_url() -> str:
    """A local URL whose port nobody listens on."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    return f"http://127.0.0.1:{port}"


def commands(url: str, work: Path) -> dict[str, list[str]]:
    """The commands that start with a Hub request, by name."""
    return {
        "fabco-dataset pull": [
            str(BIN / "fabco-dataset"), "pull", "--repo-id", DATASET,
            "--root", str(work / "pulled"), "--endpoint", url,
        ],
        "fabco-dataset validate REPO": [
            str(BIN / "fabco-dataset"), "validate", DATASET, "--endpoint", url,
        ],
        "train.py policy --repo-id": [
            sys.executable, str(REPO / "train.py"), "policy", "--repo-id", DATASET,
            "--dataset-root", str(work / "train_data"), "--output-dir", str(work / "policy"),
        ],
        "eval.py --policy REPO": [
            sys.executable, str(REPO / "eval.py"), "--policy", POLICY,
            "--env", "fabco/PegInsertion-v0", "--output-dir", str(work / "eval"),
        ],
    }  # fmt: skip


STARTUP = {
    "fabco-dataset pull": "import fabco_pipelines.dataset_cli, fabco_hub.datasets",
    "fabco-dataset validate REPO": "import fabco_pipelines.dataset_cli, fabco_hub.datasets",
    "train.py policy --repo-id": "import fabco_pipelines.train_cli, fabco_hub.datasets",
    "eval.py --policy REPO": "import fabco_pipelines.eval_cli, fabco_hub.models",
}
"""What each command imports before its first Hub request: its start-up, timed alone."""


def run(argv: list[str], env: dict[str, str], limit: float) -> dict:
    """Run ``argv``; its wall time (s), exit status, stderr lines and ``error_at``, the
    ``time.perf_counter()`` when its last stderr line was written (its one-line error)."""
    start = time.perf_counter()
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, env=env)  # fmt: skip
    lines: list[str] = []
    error_at = start
    assert process.stderr is not None
    for line in process.stderr:
        if line.strip():
            lines.append(line.rstrip("\n"))
            error_at = time.perf_counter()
    code = process.wait(timeout=limit)
    end = time.perf_counter()
    last = lines[-1][:300] if lines else ""
    return {"wall_s": end - start, "start": start, "error_at": error_at, "exit": code,
            "stderr_lines": len(lines), "stderr_last": last}  # fmt: skip


def in_process(url: str, timeout: float, deadline: float, work: Path) -> list[dict]:
    """The library's Hub calls against ``url``, timed here: wall time (s) and the error."""
    from fabco_hub.datasets import download_dataset_files, pull_dataset
    from fabco_hub.http import HubTimeouts
    from fabco_hub.models import load_model, push_model
    from fabco_policies.policy import ChunkingPolicy

    budget = HubTimeouts(connect=timeout, read=timeout, deadline=deadline)
    calls = {
        "pull_dataset": lambda: pull_dataset(DATASET, work / "pulled", endpoint=url,
                                             timeout=budget),
        "download_dataset_files": lambda: download_dataset_files(
            DATASET, work / "files", endpoint=url, timeout=budget),
        "load_model": lambda: load_model(ChunkingPolicy, POLICY, endpoint=url, timeout=budget),
        "push_model": lambda: push_model(ChunkingPolicy(hidden=8), POLICY, endpoint=url,
                                         timeout=budget),
    }  # fmt: skip
    rows = []
    for name, call in calls.items():
        start = time.perf_counter()
        try:
            call()
            error = ""
        except Exception as err:  # the one-line error is what is measured
            error = f"{type(err).__name__}: {err}"[:300]
        rows.append({"call": name, "wall_s": time.perf_counter() - start, "error": error})
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--timeout",
        type=int,
        default=1,
        help="connect and read timeout (whole s: huggingface_hub reads them as int)",
    )
    parser.add_argument("--deadline", type=float, default=5.0, help="FABCO_HUB_DEADLINE (s)")
    parser.add_argument("--output", type=Path, help="JSON file to write")
    args = parser.parse_args(argv)
    if args.output is not None and args.output.is_dir():
        parser.error(f"--output {args.output} is a folder, not a file")
    silent = SilentServer()
    hubs = {"refused": refused_url(), "silent": silent.url}
    rows, library = [], []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for hub, url in hubs.items():
                env = {
                    **os.environ,
                    "HF_ENDPOINT": url,
                    "HF_HOME": str(Path(tmp) / "hf_home"),
                    "HF_HUB_ETAG_TIMEOUT": str(args.timeout),
                    "HF_HUB_DOWNLOAD_TIMEOUT": str(args.timeout),
                    "FABCO_HUB_DEADLINE": str(args.deadline),
                    "HF_HUB_DISABLE_TELEMETRY": "1",
                }
                for name, command in commands(url, Path(tmp) / hub).items():
                    startup = min(
                        run([sys.executable, "-c", STARTUP[name]], env, 600)["wall_s"]
                        for _ in range(3)
                    )
                    silent.reset()
                    row = {"command": name, "hub": hub, "startup_s": startup,
                           **run(command, env, 600)}  # fmt: skip
                    start, error_at = row.pop("start"), row.pop("error_at")
                    row["error_after_s"] = error_at - start
                    if hub == "silent" and silent.first_connection is not None:
                        row["hub_wait_s"] = error_at - silent.first_connection
                    else:
                        row["hub_wait_s"] = row["error_after_s"] - startup
                    row["within_deadline"] = row["hub_wait_s"] <= args.deadline
                    rows.append(row)
                    print(
                        f"{name:<30} {hub:<8} wall {row['wall_s']:6.2f} s, error after "
                        f"{row['error_after_s']:6.2f} s, start-up "
                        f"{startup:5.2f} s, Hub wait {row['hub_wait_s']:5.2f} s "
                        f"(deadline {args.deadline:g} s), exit {row['exit']}, "
                        f"{row['stderr_lines']} stderr line(s)"
                    )
            for hub, url in hubs.items():
                for row in in_process(url, args.timeout, args.deadline, Path(tmp) / "lib" / hub):
                    row["hub"] = hub
                    row["within_deadline"] = row["wall_s"] <= args.deadline
                    library.append(row)
                    print(f"{row['call']:<30} {hub:<8} in-process {row['wall_s']:5.2f} s")
    finally:
        silent.close()
    if args.output is not None:
        result = {
            "timeout_s": args.timeout,
            "deadline_s": args.deadline,
            "runs": rows,
            "in_process": library,
        }
        write_results(args.output, result, "benchmarks/hub_deadline.py", argv)


if __name__ == "__main__":
    main()
