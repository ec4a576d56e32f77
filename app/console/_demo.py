"""The demo: a simulated robot server in a child process plus the console in this one."""

from __future__ import annotations

import logging
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

logger = logging.getLogger(__name__)


def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class SimServer:
    """``app.server`` on the emulated chain, run by uvicorn in a child process (its own
    cores: the control loop never shares a GIL with the console)."""

    def __init__(self, *, http_port: int | None = None, token: str | None = None,
                 recordings_dir: Path | None = None, extra_env: dict[str, str] | None = None):
        self.http_port = http_port or free_port()
        self.token = token or secrets.token_urlsafe(12)
        env = dict(os.environ)
        env.update({
            "LIMBERO_SIM": "true", "LIMBERO_HTTP_PORT": str(self.http_port),
            "LIMBERO_TOKEN": self.token, "LIMBERO_HOST": "127.0.0.1",
        })
        if recordings_dir is not None:
            env["LIMBERO_RECORDINGS_DIR"] = str(recordings_dir)
        env.update(extra_env or {})
        self._env = env
        self.process: subprocess.Popen[bytes] | None = None
        self._log: Any = None

    @property
    def ws_url(self) -> str:
        """The server's WebSocket."""
        return f"ws://127.0.0.1:{self.http_port}/ws"

    @property
    def http_url(self) -> str:
        """The server's REST base."""
        return f"http://127.0.0.1:{self.http_port}"

    def start(self, *, timeout_s: float = 30.0) -> None:
        """Start the child and wait until its robot route answers; raises with its log tail."""
        self.launch()
        self.wait_ready(timeout_s=timeout_s)

    def launch(self) -> None:
        """Start the child process and return at once (it boots for a few seconds)."""
        # A file, not a pipe: a pipe nobody reads would block the server once it fills.
        self._log = tempfile.NamedTemporaryFile(prefix="limbero-server-", suffix=".log",
                                                delete=False)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "--factory", "app.server:create_app",
             "--host", "127.0.0.1", "--port", str(self.http_port), "--log-level", "warning",
             # the server's transport bounds (ServerSettings.uvicorn_options)
             "--ws-max-size", "16384", "--h11-max-incomplete-event-size", "16384",
             "--timeout-keep-alive", "5"],
            env=self._env, stdout=self._log, stderr=subprocess.STDOUT,
        )

    def wait_ready(self, *, timeout_s: float = 30.0) -> None:
        """Wait until the launched child's robot route answers; raises with its log tail."""
        if self.process is None:
            raise RuntimeError("the robot server was not launched")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                code = self.process.returncode
                self.process = None
                raise RuntimeError(f"robot server exited ({code}): {self.log_tail()}")
            try:
                if httpx.get(self.http_url + "/api/robot/urdf", timeout=1.0).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"robot server did not answer on {self.http_url} in {timeout_s:g} s")

    def stop(self) -> None:
        """Terminate the child (its lifespan stops the robot and closes the recording)."""
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5.0)
        self.process = None

    def log_tail(self, chars: int = 2000) -> str:
        """The end of the server's output (for error messages)."""
        if self._log is None:
            return ""
        self._log.flush()
        return Path(self._log.name).read_text(errors="replace")[-chars:]


class Demo:
    """Server + console; ``url`` is the one address to open."""

    def __init__(self, console_port: int, *, recordings_dir: Path | None = None) -> None:
        self.sim = SimServer(recordings_dir=recordings_dir)
        self.sim.launch()
        try:
            # imported while the server boots in its own process (viser, open3d: ~1 s)
            from ._cli_console import ConsoleSession  # noqa: PLC0415

            # up at once, not after the server: the browser loads while the server boots
            self.console = ConsoleSession(self.sim.ws_url, self.sim.token, console_port,
                                          wait_for_server=False)
        except BaseException:
            self.sim.stop()
            raise

    def wait_ready(self, *, timeout_s: float = 30.0) -> None:
        """Wait for the server child (raises with its log tail if it fails)."""
        self.sim.wait_ready(timeout_s=timeout_s)

    @property
    def url(self) -> str:
        """A one-time login link to the console (the browser that opens it may command)."""
        return self.console.url

    def close(self) -> None:
        """Console first (it lets go of the lease), then the server."""
        self.console.close()
        self.sim.stop()
