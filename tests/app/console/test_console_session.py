"""A console started before its server (the demo's order): up at once, "connecting", and the
robot drawn and connected as soon as the server answers."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from app.console._cli_console import ConsoleSession
from app.console._demo import SimServer
from app.console._robot_rest import ServerUnavailableError

pytestmark = pytest.mark.slow


def test_a_console_started_first_draws_the_robot_once_the_server_answers(
    tmp_path: Path, port: int
) -> None:
    sim = SimServer(recordings_dir=tmp_path / "recordings",
                    extra_env={"LIMBERO_FLAT_WALL": "true"})
    console = ConsoleSession(sim.ws_url, sim.token, port, wait_for_server=False)
    try:
        assert console.app.robot.joint_names == ()  # nothing to draw yet
        assert not console.link.connected.is_set()
        sim.start(timeout_s=90)
        deadline = time.monotonic() + 60
        while not (console.app.robot.joint_names and console.link.connected.is_set()):
            assert time.monotonic() < deadline, "the console never caught up with the server"
            time.sleep(0.05)
        assert len(console.app.robot.joint_names) == 16  # 4 limbs x 4 joints
    finally:
        console.close()
        sim.stop()


def test_the_cli_console_still_fails_fast_without_a_server(port: int) -> None:
    with pytest.raises(ServerUnavailableError):
        ConsoleSession("ws://127.0.0.1:9/ws", None, port, timeout_s=0.5)
