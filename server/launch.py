"""A real ``ipwec serve`` in a subprocess, for tests and benchmarks.

:class:`LiveServer` starts ``python -m server.cli serve`` on a free loopback port with its
own data dir (a temporary one unless given) and environment, waits until ``/api/health``
answers, and stops it with SIGTERM (the server's own graceful shutdown), killing it only
if it does not exit in time. Use it as a context manager, or ``start()`` / ``stop()`` to
restart a server on the same data dir::

    with LiveServer(workers=1) as server:
        httpx.get(server.url + "/api/trials", headers=server.headers)
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO

__all__ = ["LiveServer", "ServerFailed", "free_port"]

ROOT = Path(__file__).resolve().parent.parent
HOST = "127.0.0.1"

#: the environment a test server starts with (over os.environ, under the caller's ``env``)
QUIET_ENV = {"IPWEC_LOAD_SAMPLES": "0", "IPWEC_VIEW3D": "0", "PYTHONUNBUFFERED": "1"}


class ServerFailed(RuntimeError):
    """The server exited, or did not answer /api/health in time; the message has its log."""


def free_port(host: str = HOST) -> int:
    """A TCP port nobody listens on right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class LiveServer:
    """One ``python -m server.cli serve`` process on ``HOST``.

    ``data_dir``: where trials and jobs live (None: a temporary dir removed by
    :meth:`close`). ``env``: extra variables (``IPWEC_API_TOKEN``, ``IPWEC_VIEW3D``, ...)
    over :data:`QUIET_ENV`. ``log``: the server's stdout and stderr, appended (default
    ``server.log`` in the data dir). ``ready_s``: how long :meth:`start` waits for health.
    """

    def __init__(self, data_dir: str | Path | None = None, *, workers: int = 2,
                 env: dict[str, str] | None = None, log: str | Path | None = None,
                 ready_s: float = 90.0):
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if data_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="ipwec-live-")
            data_dir = self._tmp.name
        self.data_dir = Path(data_dir)
        self.log_path = Path(log) if log else self.data_dir / "server.log"
        self.workers, self.ready_s = workers, ready_s
        self.env = {**os.environ, **QUIET_ENV, **(env or {})}
        token = self.env.get("IPWEC_API_TOKEN", "")
        #: what a client sends on every /api call (the token, when the server has one)
        self.headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.port: int | None = None
        self.proc: subprocess.Popen | None = None
        self._log: IO[bytes] | None = None

    @property
    def url(self) -> str:
        """``http://127.0.0.1:PORT`` of the running server."""
        return f"http://{HOST}:{self.port}"

    def start(self) -> "LiveServer":
        """Start the process on a new free port and wait until it is healthy."""
        if self.proc is not None and self.proc.poll() is None:
            raise RuntimeError("the server is already running")
        self.port = free_port()
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve", "--host", HOST,
             "--port", str(self.port), "--data-dir", str(self.data_dir),
             "--workers", str(self.workers)],
            cwd=ROOT, env=self.env, stdout=self._log, stderr=subprocess.STDOUT)
        try:
            self._wait_healthy()
        except BaseException:
            self.stop()
            raise
        return self

    def _wait_healthy(self) -> None:
        import httpx

        assert self.proc is not None  # started by start()
        deadline = time.monotonic() + self.ready_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise ServerFailed(f"ipwec serve exited with {self.proc.returncode}:\n"
                                   + self.tail())
            try:
                if httpx.get(self.url + "/api/health", headers=self.headers,
                             timeout=2.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.25)
        raise ServerFailed(f"ipwec serve did not answer /api/health within {self.ready_s} "
                           "s:\n" + self.tail())

    def stop(self, timeout: float = 60.0) -> bool:
        """SIGTERM, then wait up to ``timeout`` s; True if it exited by itself (False: it
        had to be killed, or was not running)."""
        by_itself = False
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=timeout)
                by_itself = True
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if self._log is not None:
            self._log.close()
            self._log = None
        return by_itself

    def close(self) -> None:
        """Stop the server and remove its temporary data dir (if it made one)."""
        self.stop()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def tail(self, n: int = 3000) -> str:
        """The last ``n`` characters of the server's log."""
        try:
            return self.log_path.read_text(errors="replace")[-n:]
        except FileNotFoundError:
            return ""

    def __enter__(self) -> "LiveServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
