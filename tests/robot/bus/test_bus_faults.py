"""Faults over the real SDK: retries, servo alerts, reboot with restore, watchdog, torque gating."""

from __future__ import annotations

import time

import pytest

from robot.bus import PRESENT_STATE, CommunicationError, DynamixelBus, InstructionError, ServoFault
from robot.sim import EmulatedChain


@pytest.mark.parametrize("fault", ["drop", "corrupt"])
def test_bad_replies_within_retries_are_survived(
    bus: DynamixelBus, chain: EmulatedChain, fault: str
) -> None:
    inject = chain.drop_replies if fault == "drop" else chain.corrupt_replies
    inject(2)
    assert bus.read("Present_Input_Voltage", "limb_0_yaw", retries=2) == pytest.approx(12.0)
    inject(2, 33)  # limb_2_pitch2 misses two sync reads in a row; the third try gets it
    state = bus.sync_read(PRESENT_STATE, retries=2)
    assert len(state) == 20


@pytest.mark.parametrize("fault", ["drop", "corrupt"])
def test_bad_replies_past_retries_raise_communication_error(
    bus: DynamixelBus, chain: EmulatedChain, fault: str
) -> None:
    inject = chain.drop_replies if fault == "drop" else chain.corrupt_replies
    inject(3)
    with pytest.raises(CommunicationError, match=r"limb_0_yaw failed after 3 tries") as info:
        bus.read("Present_Position", "limb_0_yaw", retries=2)
    assert info.value.tries == 3
    inject(2, 33)
    with pytest.raises(CommunicationError, match="sync read Present_Position for limb_2_pitch2"):
        bus.sync_read("Present_Position", retries=1)
    # The bus is still usable afterwards.
    assert bus.read("Present_Input_Voltage", "limb_0_yaw") == pytest.approx(12.0)


def test_unplugged_servo_fails_sync_read_naming_it(bus: DynamixelBus, chain: EmulatedChain) -> None:
    chain.unplug(34)
    with pytest.raises(CommunicationError, match="limb_2_wrist") as info:
        bus.sync_read("Present_Position", retries=1)
    assert info.value.names == ["limb_2_wrist"]
    chain.replug(34)
    assert len(bus.sync_read("Present_Position")) == 20


def test_torque_off_gates_motion(bus: DynamixelBus, chain: EmulatedChain) -> None:
    bus.write("Goal_Position", "limb_0_pitch1", 0.3)
    time.sleep(0.3)
    assert bus.read("Present_Position", "limb_0_pitch1") == pytest.approx(0.0, abs=1e-3)
    bus.torque_enable(["limb_0_pitch1"])
    time.sleep(0.05)
    assert bus.read("Moving", "limb_0_pitch1") == 1.0
    bus.torque_disable(["limb_0_pitch1"])
    stopped_at = bus.read("Present_Position", "limb_0_pitch1")
    assert 0.0 < stopped_at < 0.3
    time.sleep(0.2)
    assert bus.read("Present_Position", "limb_0_pitch1") == pytest.approx(stopped_at, abs=1e-3)


def test_goal_is_reached_within_the_profile_time(bus: DynamixelBus) -> None:
    name = "limb_1_pitch1"  # XM540 through 3.5:1: the profile is in joint rad/s
    speed, accel, distance = 0.4, 4.0, 0.2
    bus.write("Profile_Velocity", name, speed)
    bus.write("Profile_Acceleration", name, accel)
    expected_s = distance / speed + speed / accel  # trapezoid: cruise + one ramp
    bus.torque_enable([name])
    start = time.monotonic()
    bus.write("Goal_Position", name, distance)
    half_way_checked = False
    while True:
        q = bus.read("Present_Position", name)
        t = time.monotonic() - start
        if not half_way_checked and t > 0.4 * expected_s:
            assert q < 0.75 * distance, "moved faster than the profile allows"
            half_way_checked = True
        if abs(q - distance) < 2e-3:
            break
        assert t < expected_s + 0.25, f"goal not reached after {t:.2f} s"
        time.sleep(0.01)
    assert t > 0.8 * expected_s
    # arrived and settled: the last 2 mrad take a few physics ticks, which a loaded host delays
    settle_deadline = time.monotonic() + 0.5
    # (Moving drops below its threshold first; the velocity then settles to exactly 0)
    while bus.read("Moving", name) != 0.0 or bus.read("Present_Velocity", name) != 0.0:
        assert time.monotonic() < settle_deadline, "still moving 0.5 s after arriving"
        time.sleep(0.01)
    assert abs(bus.read("Present_Position", name) - distance) < 2e-3


def test_stall_overload_raises_decoded_fault_and_reboot_restores(
    bus: DynamixelBus, chain: EmulatedChain
) -> None:
    name, sid = "limb_3_pitch2", 43
    bus.set_operating_mode(name, "extended_position")
    bus.set_joint_limits(name, -0.8, 0.8)
    bus.write("Profile_Velocity", name, 0.3)
    limits = bus.joint_limits(name)
    bus.torque_enable([name])
    bus.write("Goal_Position", name, 0.5)
    chain.stall(sid)
    deadline = time.monotonic() + 2.0
    with pytest.raises(ServoFault) as info:
        while time.monotonic() < deadline:
            bus.sync_read(PRESENT_STATE)
            time.sleep(0.01)
    fault = info.value
    assert fault.joint == name
    assert fault.flags == ["overload"]
    assert fault.hardware_error_status == 0x20
    assert chain.register(sid, "Torque_Enable") == 0
    with pytest.raises(InstructionError, match="hardware alert is set"):
        bus.torque_enable([name])  # a faulted servo refuses torque
    chain.stall(sid, stalled=False)
    where = bus.read("Present_Position", name, raise_on_fault=False)
    bus.reboot(name)
    assert bus.hardware_error_status(name) == 0
    assert chain.register(sid, "Torque_Enable") == 1
    assert chain.register(sid, "Operating_Mode") == 4
    assert bus.joint_limits(name) == pytest.approx(limits)
    assert bus.read("Profile_Velocity", name) == pytest.approx(0.3, abs=0.01)
    # Goal = present position: the joint holds where it was, it does not resume toward 0.5.
    assert bus.read("Goal_Position", name) == pytest.approx(where, abs=2e-3)
    time.sleep(0.1)
    assert bus.read("Present_Position", name) == pytest.approx(where, abs=2e-3)


def test_injected_overload_on_a_read(bus: DynamixelBus, chain: EmulatedChain) -> None:
    chain.inject_overload(15)
    with pytest.raises(ServoFault, match="limb_0_gripper: servo fault \\(overload"):
        bus.read("Present_Position", "limb_0_gripper")
    result = bus.sync_read_with_alerts(PRESENT_STATE)
    assert result.alerts == {"limb_0_gripper"}
    assert len(result.values) == 20


def test_reboot_without_a_fault_loses_ram_but_restores_it(
    bus: DynamixelBus, chain: EmulatedChain
) -> None:
    bus.write("Profile_Acceleration", "limb_0_yaw", 2.0)  # 5 units of 0.3745 rad/s^2
    before = chain.register(11, "Profile_Acceleration")
    assert before == 5
    bus.reboot("limb_0_yaw", torque_on=False)
    assert chain.register(11, "Torque_Enable") == 0
    assert chain.register(11, "Profile_Acceleration") == before


def test_watchdog_stops_motion_and_refuses_goals_until_cleared(
    bus: DynamixelBus, chain: EmulatedChain
) -> None:
    name = "limb_2_yaw"
    bus.write("Profile_Velocity", name, 0.3)
    bus.torque_enable([name])
    bus.set_watchdog(0.1, [name])
    bus.write("Goal_Position", name, 1.0)
    time.sleep(0.4)  # silence on the bus for 4 watchdog periods
    q_stop = bus.read("Present_Position", name)
    assert bus.read("Bus_Watchdog", name) == -1.0
    assert 0.0 < q_stop < 0.2
    time.sleep(0.2)
    assert bus.read("Present_Position", name) == pytest.approx(q_stop, abs=1e-3)
    assert chain.register(31, "Torque_Enable") == 1  # stopped, still holding
    with pytest.raises(InstructionError, match="data range error"):
        bus.write("Goal_Position", name, 0.5)
    bus.set_watchdog(0.0, [name])
    bus.write("Goal_Position", name, q_stop + 0.01)
    time.sleep(0.4)  # the position loop closes a small error in ~70 ms steps (its P gain)
    assert bus.read("Present_Position", name) == pytest.approx(q_stop + 0.01, abs=2e-3)
