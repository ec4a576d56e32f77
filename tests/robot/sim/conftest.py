"""Fixtures: an emulated chain of the 20 contract IDs and a raw SDK port on it."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from dynamixel_sdk import PacketHandler

from robot.bus._port import LowLatencyPortHandler
from robot.sim import EmulatedChain
from robot.sim._cli import plain_chain_servos


@dataclass
class RawLink:
    """The real SDK's port and packet handler on the emulator's pty."""

    port: LowLatencyPortHandler
    packet: PacketHandler

    @classmethod
    def open(cls, device_path: str) -> RawLink:
        """Open ``device_path`` at 4 Mbit/s with a ~200 ms packet timeout: these raw SDK calls
        have no retries, and the shared test machine stalls threads for ~100 ms at times."""
        port = LowLatencyPortHandler(device_path, latency_timer_ms=100.0)
        assert port.openPort() and port.setBaudRate(4_000_000)
        return cls(port, PacketHandler(2.0))

    def close(self) -> None:
        """Close the port."""
        self.port.closePort()


@pytest.fixture
def chain() -> Iterator[EmulatedChain]:
    emulator = EmulatedChain(plain_chain_servos(), overload_time_s=0.2)
    emulator.start()
    yield emulator
    emulator.stop()


@pytest.fixture
def link(chain: EmulatedChain) -> Iterator[RawLink]:
    raw = RawLink.open(chain.device_path)
    yield raw
    raw.close()
