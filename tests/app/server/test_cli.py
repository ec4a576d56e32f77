"""``limbero server`` as a process: prints its URL and token, serves, refuses bad arguments.

The hardware path (``--device``) runs against ``limbero sim-bus``, the emulated chain on a pty in a
process of its own, exactly as it would open a U2D2's ``/dev/ttyUSB0``.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from app import protocol as p
from app.server import ScriptClient

LIMBERO = [sys.executable, "-m", "app.cli"]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture
def processes() -> Iterator[list[subprocess.Popen[str]]]:
    """Processes this test starts; each is ended by its PID afterwards."""
    started: list[subprocess.Popen[str]] = []
    yield started
    for process in reversed(started):
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=5)


def _start_server(processes: list[subprocess.Popen[str]], tmp_path: Path,
                  *args: str) -> tuple[subprocess.Popen[str], str, str]:
    port = _free_port()
    process = subprocess.Popen(
        [*LIMBERO, "server", *args, "--port", str(port), "--recordings",
         str(tmp_path / "rec")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    processes.append(process)
    assert process.stdout is not None
    first = process.stdout.readline()
    match = re.match(r"limbero server: (http://127\.0\.0\.1:\d+/)#token=(\S+)", first)
    assert match, first
    url, token = match.group(1), match.group(2)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(url + "api/status", timeout=1).status_code == 200:
                return process, url, token
        except httpx.TransportError:
            pass
        if process.poll() is not None:
            raise AssertionError(f"server exited: {process.stdout.read()[-2000:]}")
        time.sleep(0.1)
    raise AssertionError("server did not answer in 60 s")


@pytest.mark.slow
def test_sim_server_prints_url_and_token_and_serves(processes: list[subprocess.Popen[str]],
                                                    tmp_path: Path) -> None:
    process, url, token = _start_server(processes, tmp_path, "--sim", "--flat-wall")
    assert len(token) >= 16
    status = httpx.get(url + "api/status", timeout=5).json()
    assert status["mode"] == "sim" and status["robot_running"]
    client = ScriptClient(url.replace("http", "ws") + "ws", token=token)
    client.connect()
    try:
        assert client.role == "controller"
        assert client.send(p.Stop(id="cli-stop")).accepted
    finally:
        client.close()
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=30) in (0, 130)
    assert list((tmp_path / "rec").glob("*.mcap"))


@pytest.mark.slow
def test_hardware_path_on_the_emulated_chain(processes: list[subprocess.Popen[str]],
                                             tmp_path: Path) -> None:
    bus = subprocess.Popen([*LIMBERO, "sim-bus"], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    processes.append(bus)
    assert bus.stdout is not None
    device = bus.stdout.readline().strip()
    assert device.startswith("/dev/"), device
    _, url, token = _start_server(processes, tmp_path, "--device", device, "--baudrate", "4000000",
                                  "--token", "a-token-of-my-own")
    assert token == "a-token-of-my-own"
    status = httpx.get(url + "api/status", timeout=5).json()
    assert status["mode"] == "hardware" and status["robot_running"]
    client = ScriptClient(url.replace("http", "ws") + "ws")
    client.connect()
    try:
        frame = client.latest()
        assert {j.name for j in frame.joints} == set(p.JOINT_NAMES)
    finally:
        client.close()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--sim", "--baudrate", "12345"], "baudrate"),
        (["--sim", "--port", "/dev/ttyUSB0"], "the serial device of the chain is --device"),
        ([], "choose the robot: --sim, or --device"),
        (["--sim", "--host", "example.org"], "IP address"),
        (["--sim", "--token", "short"], "token"),
        (["--sim", "--terrain", "/nonexistent.pcd"], "does not exist"),
    ],
)
def test_bad_arguments_exit_2_with_a_reason(args: list[str], fragment: str) -> None:
    done = subprocess.run([*LIMBERO, "server", *args], capture_output=True, text=True, check=False,
                          timeout=60)
    assert done.returncode == 2
    assert fragment in done.stderr and "Traceback" not in done.stderr
    assert done.stdout == ""


def test_sim_and_device_are_exclusive() -> None:
    done = subprocess.run([*LIMBERO, "server", "--sim", "--device", "/dev/null"],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2
    assert "not allowed with" in done.stderr


def _settings_of(args: list[str], environ: dict[str, str]) -> dict[str, object]:
    from app.cli import sub_parser  # noqa: PLC0415
    from app.server import _cli  # noqa: PLC0415

    return _cli.load_settings_values(sub_parser("server", _cli).parse_args(args), environ)


def test_a_toml_file_sets_what_the_command_line_and_environment_leave(tmp_path: Path) -> None:
    config = tmp_path / "server.toml"
    config.write_text('sim = true\nhttp_port = 8123\ntoken = "from-the-file-1"\n'
                      'telemetry_rate_hz = 20.0\n')
    values = _settings_of(["--config", str(config), "--port", "9000"],
                          {"LIMBERO_TOKEN": "from-the-environment"})
    # the file's sim and rate stay; the flag beats the file's port; the variable its token
    assert values == {"sim": True, "http_port": 9000, "telemetry_rate_hz": 20.0}


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("sim = true\nhttp_prot = 8000\n", "http_prot"),  # a misspelt key is named
        ("sim = true\ntelemetry_rate_hz = 1000.0\n", "telemetry_rate_hz"),
        ("sim = \n", "not valid TOML"),
    ],
)
def test_a_bad_toml_file_is_refused_in_words(tmp_path: Path, text: str, fragment: str) -> None:
    config = tmp_path / "server.toml"
    config.write_text(text)
    done = subprocess.run([*LIMBERO, "server", "--config", str(config)], capture_output=True,
                          text=True, timeout=60, check=False)
    assert done.returncode == 2, done.stderr
    assert fragment in done.stderr and "Traceback" not in done.stderr
