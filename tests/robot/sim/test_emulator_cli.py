"""``limbero sim-bus`` prints a device path on its first line that the real SDK can ping."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

LIMBERO = Path(sys.executable).with_name("limbero")


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(LIMBERO), "sim-bus", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )


def _ping_all(path: str, ids: list[int]) -> dict[int, int]:
    port = PortHandler(path)
    assert port.openPort() and port.setBaudRate(4_000_000)
    packet = PacketHandler(2.0)
    models: dict[int, int] = {}
    try:
        for i in ids:
            for _ in range(3):  # the SDK's own 34 ms timeout; retry a loaded-host miss
                model, result, _ = packet.ping(port, i)
                if result == COMM_SUCCESS:
                    models[i] = model
                    break
    finally:
        port.closePort()
    return models


@pytest.mark.parametrize("args", [["--plain"], []])
def test_first_line_is_a_pingable_device_and_sigterm_stops_it(args: list[str]) -> None:
    proc = _start(*args)
    try:
        assert proc.stdout is not None and proc.stderr is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/"), (path, proc.stderr.read() if proc.poll() else "")
        assert os.path.exists(path)
        ids = [10 * (limb + 1) + k for limb in range(4) for k in range(1, 6)]
        models = _ping_all(path, ids)
        assert sorted(models) == ids
        assert models[11] == 1120 and models[14] == 1020
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_bad_arguments_exit_2_with_a_message(tmp_path: Path) -> None:
    proc = _start("--plain", "--terrain", str(tmp_path / "x.pcd"))
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "--plain takes no" in err
    proc = _start("--terrain", str(tmp_path / "missing.pcd"))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "missing.pcd" in err
