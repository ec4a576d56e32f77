"""Fixtures: an emulated 20-servo chain on a pty, and a DynamixelBus connected to it (real SDK)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from robot.bus import DynamixelBus, MotorSpec
from robot.sim import EmulatedChain

LIMB_JOINTS = ("yaw", "pitch1", "pitch2", "wrist", "gripper")


def limbero_motors() -> dict[str, MotorSpec]:
    """The 20 servos of docs/architecture.md: IDs 10(i+1)+1..+5, reducers on the pitch joints."""
    motors: dict[str, MotorSpec] = {}
    for limb in range(4):
        for k, joint in enumerate(LIMB_JOINTS, start=1):
            model = "XM540-W270" if joint in ("yaw", "pitch1", "pitch2") else "XM430-W350"
            reduction = 3.5 if joint in ("pitch1", "pitch2", "wrist") else 1.0
            sign = -1 if joint == "pitch2" else 1
            motors[f"limb_{limb}_{joint}"] = MotorSpec(
                id=10 * (limb + 1) + k, model=model, reduction=reduction, sign=sign,
                homing_offset_rad=0.1 if joint == "yaw" else 0.0, efficiency=0.9,
            )
    return motors


@pytest.fixture
def motors() -> dict[str, MotorSpec]:
    return limbero_motors()


@pytest.fixture
def chain(motors: dict[str, MotorSpec]) -> Iterator[EmulatedChain]:
    """The emulator, started; yields it (its ``device_path`` is the port), stops it after."""
    emulator = EmulatedChain(list(motors.values()), overload_time_s=0.2)
    emulator.start()
    yield emulator
    emulator.stop()


@pytest.fixture
def port(chain: EmulatedChain) -> str:
    return chain.device_path


@pytest.fixture
def bus(port: str, motors: dict[str, MotorSpec]) -> Iterator[DynamixelBus]:
    """A DynamixelBus connected through the real dynamixel-sdk to the emulated chain."""
    # A 40 ms latency budget (82 ms packet timeout), not the 1 ms the robot uses: the emulator
    # shares two cores with other engineers' test runs (load 6-8 measured), and one scheduling
    # stall of ~100 ms must not eat all three tries. bench/bus.py measures with 1 ms.
    b = DynamixelBus(port, 4_000_000, motors, latency_timer_ms=40.0)
    b.connect()
    yield b
    b.disconnect()
