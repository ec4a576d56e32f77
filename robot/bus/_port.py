"""The SDK's PortHandler with a per-port latency timer and a read that waits instead of spinning.

``dynamixel_sdk.PortHandler`` computes its packet timeout from a module-wide ``LATENCY_TIMER``
(16 ms, the FTDI default) and polls the port in a busy loop. We set the U2D2's latency timer to
1 ms, so the timeout can shrink to match; and when no byte is waiting, ``readPort`` blocks in
``select`` for up to ``poll_s`` so the CPU (and, with an in-process emulator, the GIL) is free.
The packet logic stays the SDK's own.
"""

from __future__ import annotations

import select

from dynamixel_sdk import PortHandler


class LowLatencyPortHandler(PortHandler):  # type: ignore[misc]
    """A ``PortHandler`` whose packet timeout uses ``latency_timer_ms`` instead of 16 ms."""

    def __init__(self, port_name: str, latency_timer_ms: float = 1.0, poll_s: float = 0.0005):
        if latency_timer_ms < 0:
            raise ValueError(f"latency_timer_ms must be >= 0, got {latency_timer_ms}")
        super().__init__(port_name)
        self.latency_timer_ms = float(latency_timer_ms)
        self.poll_s = float(poll_s)

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 (SDK name)
        """Timeout [ms] = bytes on the wire + twice the latency timer + 2 ms, as the SDK does."""
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (
            self.tx_time_per_byte * packet_length + self.latency_timer_ms * 2.0 + 2.0
        )

    def readPort(self, length: int) -> bytes:  # noqa: N802 (SDK name)
        """Up to ``length`` bytes; if none are waiting, wait up to ``poll_s`` for some."""
        data: bytes = self.ser.read(length)
        if data or self.poll_s <= 0:
            return data
        ready, _, _ = select.select([self.ser.fileno()], [], [], self.poll_s)
        if ready:
            data = self.ser.read(length)
        return data
