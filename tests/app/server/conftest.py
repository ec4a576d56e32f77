"""Fixtures: a real uvicorn on 127.0.0.1 (free port, own thread) serving a --sim robot server.

The robot behind it is the real ``RobotSystem`` on the real bus, talking to the emulated servo
chain on a pty with the climbing model; nothing here is mocked.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import uvicorn
from fastapi import FastAPI

from app.server import ScriptClient, ServerSettings, create_app
from app.server._hub import ServerHub
from app.server._robot_link import RobotLink

TOKEN = "test-control-token"
SIM_WALL: dict[str, Any] = {"flat_wall": True}
"""The simulated wall the shared fixtures use: flat (every grip holds, nothing to score at
start, so a server is up in well under a second). The climb, session-file and map tests start
their own servers on the scored synthetic field (``flat_wall=False``)."""


@dataclass
class RunningServer:
    """A started server: its URLs, token, app (for white-box checks) and recordings folder."""

    app: FastAPI
    settings: ServerSettings
    http_url: str
    ws_url: str
    token: str
    recordings_dir: Path
    uvicorn_server: uvicorn.Server
    thread: threading.Thread

    @property
    def hub(self) -> ServerHub:
        hub: ServerHub = self.app.state.hub
        return hub

    @property
    def robot(self) -> RobotLink:
        robot: RobotLink = self.app.state.robot
        return robot

    def stop(self) -> None:
        """Shut uvicorn down (runs the lifespan's shutdown: robot, chain, recorder)."""
        self.uvicorn_server.should_exit = True
        self.thread.join(timeout=60.0)
        assert not self.thread.is_alive(), "uvicorn did not shut down"

    def session_file(self) -> Path:
        files = sorted(self.recordings_dir.glob("*.mcap"))
        assert len(files) == 1, files
        return files[0]


def start_server(tmp_path: Path, **overrides: Any) -> RunningServer:
    """Start a simulated robot server on a free loopback port; wait until it serves."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    values: dict[str, Any] = {"sim": True, "http_port": port, "token": TOKEN,
                              "recordings_dir": tmp_path / "recordings", **SIM_WALL}
    values.update(overrides)
    settings = ServerSettings(**values)
    app = create_app(settings)
    options = {**settings.uvicorn_options(), "ws_ping_interval": None}
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                            lifespan="on", **options)  # type: ignore[arg-type]
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]},
                              name="uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + 120.0
    while not server.started:
        if not thread.is_alive():
            raise RuntimeError("the server failed to start (see the log)")
        if time.monotonic() > deadline:
            server.should_exit = True
            raise TimeoutError("the server did not start in 120 s")
        time.sleep(0.05)
    return RunningServer(app, settings, f"http://127.0.0.1:{port}", f"ws://127.0.0.1:{port}/ws",
                         TOKEN, settings.recordings_dir, server, thread)


@pytest.fixture
def server(tmp_path: Path) -> Iterator[RunningServer]:
    """A fresh simulated server for one test."""
    running = start_server(tmp_path)
    try:
        yield running
    finally:
        running.stop()


@pytest.fixture
def server_factory(tmp_path: Path) -> Iterator[Callable[..., RunningServer]]:
    """Start servers with overridden settings (``server_factory(telemetry_rate_hz=20)``); a test
    may stop one itself (to read its session file), the rest stop at the end."""
    started: list[RunningServer] = []

    def make(**overrides: Any) -> RunningServer:
        running = start_server(tmp_path / f"server{len(started)}", **overrides)
        started.append(running)
        return running

    yield make
    for running in started:
        if running.thread.is_alive():
            running.stop()


@pytest.fixture(scope="module")
def shared_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningServer]:
    """One simulated server for a module whose tests do not move the robot."""
    running = start_server(tmp_path_factory.mktemp("shared"))
    try:
        yield running
    finally:
        running.stop()


@pytest.fixture(scope="module")
def module_server_factory(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[Callable[..., RunningServer]]:
    """Servers shared by one module's tests: ``get(name, **overrides)`` starts the server
    ``name`` on first use and returns the same one after; all stop at the module's end."""
    started: dict[str, RunningServer] = {}

    def get(name: str, **overrides: Any) -> RunningServer:
        if name not in started:
            started[name] = start_server(tmp_path_factory.mktemp(name), **overrides)
        return started[name]

    yield get
    for running in started.values():
        if running.thread.is_alive():
            running.stop()


@pytest.fixture(scope="module")
def patient_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningServer]:
    """A module's server with a 5 s heartbeat timeout, for long runs of commands that are not
    about the link (a loaded host may stall a client's heartbeat thread for over 0.5 s)."""
    running = start_server(tmp_path_factory.mktemp("patient"), heartbeat_timeout_s=5.0)
    try:
        yield running
    finally:
        running.stop()


@pytest.fixture
def client_factory() -> Iterator[Callable[..., ScriptClient]]:
    """Connect clients (closed at the end of the test): ``client_factory(server, token=...)``."""
    clients: list[ScriptClient] = []
    servers: list[RunningServer] = []

    def make(running: RunningServer, *, connect: bool = True, **kwargs: Any) -> ScriptClient:
        client = ScriptClient(running.ws_url, **kwargs)
        clients.append(client)
        servers.append(running)
        if connect:
            client.connect()
        return client

    yield make
    for client in clients:
        client.close()
    deadline = time.monotonic() + 5.0  # the next test must find the lease free
    while any(s.hub.clients for s in servers) and time.monotonic() < deadline:
        time.sleep(0.01)


# A process that only sleeps 1 ms at a time and reports every gap over 30 ms: the times the
# whole machine did not run (this VM is paused by its host for 15-150 ms, 2-6 times a second).
_PAUSE_PROBE = """
import json, signal, sys, time
gaps, stop = [], []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
print("ready", flush=True)
last = time.monotonic()
while not stop:
    time.sleep(0.001)
    now = time.monotonic()
    if now - last > 0.030:
        gaps.append((last, now))
    last = now
print(json.dumps(gaps), flush=True)
"""


class HostPauses:
    """``with HostPauses() as pauses: ...`` then ``pauses.within(t0, t1)`` [s]: how much of
    ``[t0, t1]`` (``time.monotonic()``) the machine spent paused, seen from a process of its
    own. Timing tests subtract it: no code in a paused guest can keep a deadline."""

    def __enter__(self) -> HostPauses:
        self._proc = subprocess.Popen([sys.executable, "-c", _PAUSE_PROBE],
                                      stdout=subprocess.PIPE, text=True)
        assert self._proc.stdout is not None
        self._proc.stdout.readline()  # "ready"
        self.gaps: list[tuple[float, float]] = []
        return self

    def __exit__(self, *exc: object) -> None:
        self._proc.send_signal(signal.SIGTERM)
        out, _ = self._proc.communicate(timeout=10)
        self.gaps = [tuple(g) for g in json.loads(out.splitlines()[-1])]  # type: ignore[misc]

    def within(self, t0: float, t1: float) -> float:
        """Seconds of ``[t0, t1]`` inside a reported gap."""
        return sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in self.gaps)


@pytest.fixture
def host_pauses() -> type[HostPauses]:
    """The :class:`HostPauses` probe."""
    return HostPauses
