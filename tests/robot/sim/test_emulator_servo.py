"""One emulated servo's physics, stepped directly (deterministic), and the load model seam."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import pytest
from dynamixel_sdk import COMM_SUCCESS

from robot.bus._tables import RAD_PER_TICK, RAD_S_PER_VELOCITY_UNIT, model_table
from robot.sim import EmulatedChain
from robot.sim._servo import OVERHEAT_BIT, OVERLOAD_BIT, EmulatedServo

from .conftest import RawLink

XM540 = model_table("XM540-W270")


def servo(overload_fraction: float = 0.9) -> EmulatedServo:
    s = EmulatedServo(11, XM540, overload_fraction=overload_fraction, overload_time_s=0.2)
    s.set("Torque_Enable", 1)
    return s


def run(s: EmulatedServo, seconds: float, load_nm: float = 0.0, dt: float = 0.001) -> None:
    for _ in range(round(seconds / dt)):
        s.step(dt, load_nm)


def test_profile_zero_moves_at_the_loaded_speed_of_the_model() -> None:
    free, loaded = servo(), servo()
    for s in (free, loaded):
        s.set("Goal_Position", 2048 + 4000)
    run(free, 0.2)
    run(loaded, 0.2, load_nm=0.5 * XM540.stall_torque_nm)
    free_speed = free.velocity_tick_s * RAD_PER_TICK
    assert free_speed == pytest.approx(XM540.no_load_speed_rad_s, rel=0.02)
    assert loaded.velocity_tick_s * RAD_PER_TICK == pytest.approx(free_speed / 2, rel=0.02)


def test_trapezoid_takes_distance_over_speed_plus_one_ramp() -> None:
    s = servo()
    s.set("Profile_Velocity", 50)  # 50 x 0.229 rpm = 1.199 rad/s at the horn
    s.set("Profile_Acceleration", 20)  # 20 x 214.577 rev/min^2 = 7.49 rad/s^2
    s.set("Goal_Position", 2048 + 1024)  # a quarter turn
    v = 50 * RAD_S_PER_VELOCITY_UNIT
    a = 20 * 214.577 * 2 * math.pi / 3600
    expected = (math.pi / 2) / v + v / a
    t = 0.0
    while abs(s.position_tick - (2048 + 1024)) > 0.5:
        s.step(0.001, 0.0)
        t += 0.001
        assert t < 2 * expected
    assert t == pytest.approx(expected, rel=0.03)


def test_holding_current_follows_the_load_through_kt() -> None:
    s = servo()
    run(s, 0.05, load_nm=2.0)
    assert s.current_a == pytest.approx(-2.0 / XM540.torque_constant_nm_per_a, rel=1e-6)
    s.set("Torque_Enable", 0)
    run(s, 0.01, load_nm=2.0)
    assert s.current_a == 0.0


def test_sustained_overload_latches_and_cuts_torque_short_one_does_not() -> None:
    s = servo()
    heavy = 0.95 * XM540.stall_torque_nm
    run(s, 0.15, load_nm=heavy)
    run(s, 0.05, load_nm=0.0)  # relief before 0.2 s: no fault
    assert s.hardware_error == 0 and s.torque_enabled
    run(s, 0.25, load_nm=heavy)
    assert s.hardware_error == OVERLOAD_BIT
    assert not s.torque_enabled
    assert s.error_byte() & 0x80


def test_stall_ramps_the_current_into_an_overload() -> None:
    s = servo()
    s.stalled = True
    s.set("Goal_Position", 2048 + 500)
    run(s, 0.1)
    assert s.position_tick == 2048.0
    assert s.current_a > 0.3 * XM540.stall_current_a
    run(s, 0.5)
    assert s.hardware_error == OVERLOAD_BIT


def test_temperature_rises_with_current_and_overheats() -> None:
    s = servo(overload_fraction=10.0)  # never overload: see the heat
    run(s, 60.0, load_nm=0.8 * XM540.stall_torque_nm, dt=0.01)
    assert 30.0 < s.temperature_c < 80.0
    s.set("Temperature_Limit", 30)
    run(s, 0.02, load_nm=0.0)
    assert s.hardware_error & OVERHEAT_BIT


def test_position_limits_bound_motion_in_position_mode() -> None:
    s = servo()
    s.set("Max_Position_Limit", 2100)
    s.set("Goal_Position", 2100)
    run(s, 0.5)
    assert s.position_tick == pytest.approx(2100)
    assert s.write(116, (3000).to_bytes(4, "little")) == 0x06  # refused: data limit
    assert s.get("Goal_Position") == 2100


def test_watchdog_trips_without_instructions() -> None:
    s = servo()
    s.set("Bus_Watchdog", 5)  # 100 ms
    s.set("Goal_Position", 2048 + 3000)
    run(s, 0.09)
    s.instruction_received()
    run(s, 0.09)
    assert s.get("Bus_Watchdog") == 5
    run(s, 0.02)
    assert s.get("Bus_Watchdog") == -1
    stopped = s.position_tick
    run(s, 0.1)
    assert s.position_tick == pytest.approx(stopped, abs=1.0)
    assert s.torque_enabled


class SpringLoad:
    """A LoadModel: a torsion spring on servo 32's horn, k [N·m/rad]; counts its calls."""

    def __init__(self, k: float) -> None:
        self.k = k
        self.calls = 0

    def horn_torques(
        self, horn_positions_rad: Mapping[int, float], torque_enabled: Mapping[int, bool],
        dt_s: float,
    ) -> dict[int, float]:
        assert dt_s > 0 and set(horn_positions_rad) == set(torque_enabled)
        self.calls += 1
        return {32: -self.k * horn_positions_rad[32]}


def test_load_model_drives_present_current_over_the_sdk() -> None:
    load = SpringLoad(k=2.0)
    chain = EmulatedChain({31: "XM540-W270", 32: "XM540-W270"}, load)
    chain.start()
    link = RawLink.open(chain.device_path)
    try:
        p, port = link.packet, link.port
        assert p.write1ByteTxRx(port, 32, 64, 1) == (COMM_SUCCESS, 0)
        assert p.write4ByteTxRx(port, 32, 116, 2048 + 512) == (COMM_SUCCESS, 0)  # +pi/4
        time.sleep(0.5)
        raw, result, _ = p.read2ByteTxRx(port, 32, 126)
        assert result == COMM_SUCCESS
        current = raw - 65536 if raw > 32767 else raw
        expected = 2.0 * (math.pi / 4) / XM540.torque_constant_nm_per_a / 0.00269
        assert current == pytest.approx(expected, abs=2)
        assert load.calls > 50
    finally:
        link.close()
        chain.stop()


def test_low_supply_latches_input_voltage_error_but_keeps_torque(
    link: RawLink, chain: EmulatedChain
) -> None:
    p, port = link.packet, link.port
    assert p.write1ByteTxRx(port, 42, 64, 1) == (COMM_SUCCESS, 0)
    chain.set_input_voltage(9.0, 42)  # below Min_Voltage_Limit 9.5 V
    time.sleep(0.05)
    volts, result, error = p.read2ByteTxRx(port, 42, 144)
    assert (volts, result) == (90, COMM_SUCCESS) and error & 0x80
    assert p.read1ByteTxRx(port, 42, 70)[0] == 0x01
    assert chain.register(42, "Torque_Enable") == 1  # factory Shutdown 52 excludes bit 0


class BrokenLoad:
    """A LoadModel that fails: the chain must keep answering."""

    def horn_torques(
        self, horn_positions_rad: Mapping[int, float], torque_enabled: Mapping[int, bool],
        dt_s: float,
    ) -> dict[int, float]:
        raise RuntimeError("load model bug")


def test_a_failing_load_model_does_not_silence_the_chain() -> None:
    chain = EmulatedChain({11: "XM540-W270"}, BrokenLoad())
    chain.start()
    link = RawLink.open(chain.device_path)
    try:
        assert link.packet.ping(link.port, 11)[:2] == (1120, COMM_SUCCESS)
    finally:
        link.close()
        chain.stop()


def test_the_position_loop_follows_a_moving_goal_with_the_p_gains_lag() -> None:
    """A P-only position loop needs an error to run the motor: the horn trails a goal that
    moves at constant speed by speed x PWM_FULL / (KPP x free speed), ~70 ms for an XM540 at
    the factory P gain, and moves smoothly (no stop-and-go between the goals). A higher P
    gain follows closer."""
    def lag_s(p_gain: int) -> tuple[float, list[float]]:
        s = servo()
        s.set("Position_P_Gain", p_gain)
        speed_tick_s = 0.2 / RAD_PER_TICK  # 0.2 rad/s at the horn
        speeds = []
        goal = 2048.0
        for i in range(1500):  # 1.5 s; a new goal every 5 ms, as the bus writes them
            if i % 5 == 0:
                goal = 2048.0 + speed_tick_s * (i + 5) * 0.001
                s.set("Goal_Position", round(goal))
            s.step(0.001, 0.0)
            if i > 1000:
                speeds.append(s.velocity_tick_s * RAD_PER_TICK)
        trailing_ticks = 2048.0 + speed_tick_s * 1.5 - s.position_tick
        return trailing_ticks / speed_tick_s, speeds

    kpp = 800 / 128.0
    expected = 885.0 / (kpp * XM540.no_load_speed_rad_s / RAD_PER_TICK)
    factory, speeds = lag_s(800)
    assert factory == pytest.approx(expected, rel=0.15)
    assert 0.05 < factory < 0.1
    assert min(speeds) > 0.1 and max(speeds) < 0.3  # smooth at about the goal's 0.2 rad/s
    stiffer, _ = lag_s(1600)
    assert stiffer == pytest.approx(factory / 2, rel=0.2)
