"""The port drains a late reply after a failed exchange, so it cannot pose as the next one."""

from __future__ import annotations

import os
import threading
import time
import tty

from robot.bus._port import LowLatencyPortHandler


def _open_pty_port() -> tuple[int, LowLatencyPortHandler]:
    master, slave = os.openpty()
    tty.setraw(master)
    port = LowLatencyPortHandler(os.ttyname(slave), latency_timer_ms=1.0)
    os.close(slave)
    assert port.openPort()
    return master, port


def test_drain_discards_bytes_that_trickle_in_then_returns_on_silence() -> None:
    master, port = _open_pty_port()
    try:
        late = bytes(range(40))

        def trickle() -> None:  # the rest of a late status packet, 4 bytes per ms
            for i in range(0, len(late), 4):
                os.write(master, late[i : i + 4])
                time.sleep(0.001)

        writer = threading.Thread(target=trickle)
        writer.start()
        time.sleep(0.002)
        dropped = port.drain_line()
        writer.join()
        assert dropped > 0
        # nothing of the late reply is left for the next exchange to read
        os.write(master, b"\xff\xff\xfd")
        time.sleep(0.01)
        assert port.readPort(64) == b"\xff\xff\xfd"
    finally:
        port.closePort()
        os.close(master)


def test_drain_on_a_quiet_line_costs_about_the_idle_time() -> None:
    master, port = _open_pty_port()
    try:
        start = time.monotonic()
        assert port.drain_line() == 0
        assert time.monotonic() - start < 0.5
    finally:
        port.closePort()
        os.close(master)
