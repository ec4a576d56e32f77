"""The SDK's PortHandler with a per-port latency timer and a read that waits instead of spinning.

``dynamixel_sdk.PortHandler`` computes its packet timeout from a module-wide ``LATENCY_TIMER``
(16 ms, the FTDI default) and polls the port in a busy loop. We set the U2D2's latency timer to
1 ms, so the timeout can shrink to match; and when no byte is waiting, ``readPort`` blocks in
``select`` until a byte comes or the packet times out, so the CPU (and, with an in-process
emulator, the GIL) is free meanwhile. The packet logic stays the SDK's own.
"""

from __future__ import annotations

import os
import select

from dynamixel_sdk import PortHandler


class LowLatencyPortHandler(PortHandler):  # type: ignore[misc]
    """A ``PortHandler`` whose packet timeout uses ``latency_timer_ms`` instead of 16 ms."""

    def __init__(self, port_name: str, latency_timer_ms: float = 1.0):
        if latency_timer_ms < 0:
            raise ValueError(f"latency_timer_ms must be >= 0, got {latency_timer_ms}")
        super().__init__(port_name)
        self.latency_timer_ms = float(latency_timer_ms)

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 (SDK name)
        """Timeout [ms] = bytes on the wire + twice the latency timer + 2 ms, as the SDK does."""
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (
            self.tx_time_per_byte * packet_length + self.latency_timer_ms * 2.0 + 2.0
        )

    def readPort(self, length: int) -> bytes:  # noqa: N802 (SDK name)
        """Up to ``length`` bytes; if none are waiting, block until some come or the packet
        timeout [ms] runs out (the SDK then sees the timeout on its next check)."""
        data: bytes = self.ser.read(length)
        if data:
            return data
        left_ms = self.packet_timeout - self.getTimeSinceStart()
        if left_ms > 0:
            ready, _, _ = select.select([self.ser.fileno()], [], [], left_ms / 1000.0)
            if ready:
                data = self.ser.read(length)
        return data


    def drain_line(self, *, max_ms: float = 20.0) -> int:
        """Discard bytes until the line has been quiet for twice the latency timer + 1 ms.

        After a timed-out exchange the rest of the late reply may still be on its way; the
        SDK clears the port only before it sends, so those bytes would land inside the next
        exchange's reply and be read as it (a wrong position, a phantom CRC error). Waiting
        for silence costs ~3 ms once per failure. Returns the number of bytes discarded;
        gives up after ``max_ms`` of continuous chatter.
        """
        idle_s = (self.latency_timer_ms * 2.0 + 1.0) / 1000.0
        give_up = self.getCurrentTime() + max_ms
        dropped = 0
        while self.getCurrentTime() < give_up:
            ready, _, _ = select.select([self.ser.fileno()], [], [], idle_s)
            if not ready:
                break
            dropped += len(self.ser.read(self.ser.in_waiting or 1))
        self.ser.reset_input_buffer()
        return dropped


def usb_latency_timer_ms(port: str, sysfs_root: str = "/sys/bus/usb-serial/devices") -> int | None:
    """The FTDI/U2D2 latency timer [ms] the kernel uses for ``port`` (``/dev/ttyUSB0``), or None
    when the port is not a USB serial adapter (a pty, a missing device)."""
    name = os.path.basename(os.path.realpath(port))
    path = os.path.join(sysfs_root, name, "latency_timer")
    try:
        with open(path, encoding="ascii") as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None
