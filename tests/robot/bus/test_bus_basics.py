"""DynamixelBus over the real dynamixel-sdk and the emulated chain: ping, read/write, sync I/O."""

from __future__ import annotations

import math
import time

import pytest

from robot.bus import (
    GOAL_MOTION,
    PRESENT_STATE,
    DynamixelBus,
    InstructionError,
    ModelMismatchError,
    MotorSpec,
)
from robot.errors import UnknownNameError
from robot.sim import EmulatedChain


def test_connect_pings_all_20_and_sets_return_delay_zero(
    bus: DynamixelBus, chain: EmulatedChain, motors: dict[str, MotorSpec]
) -> None:
    assert len(motors) == 20
    for name, motor in motors.items():
        assert bus.ping(name) == (1120 if motor.model == "XM540-W270" else 1020)
        assert chain.register(motor.id, "Return_Delay_Time") == 0


def test_unplugged_id_is_named_at_connect(
    chain: EmulatedChain, port: str, motors: dict[str, MotorSpec]
) -> None:
    chain.unplug(23)
    bus = DynamixelBus(port, 4_000_000, motors)
    with pytest.raises(ModelMismatchError, match=r"limb_1_pitch2 \(ID 23\)") as info:
        bus.connect()
    assert info.value.missing == {"limb_1_pitch2": 23}
    assert not bus.is_connected
    chain.replug(23)
    bus.connect()
    assert bus.is_connected
    bus.disconnect()


def test_wrong_model_is_named_at_connect(chain: EmulatedChain, port: str) -> None:
    motors = {
        "limb_0_yaw": MotorSpec(11, "XM430-W350"),
        "limb_0_wrist": MotorSpec(14, "XM430-W350"),
    }
    bus = DynamixelBus(port, 4_000_000, motors)
    with pytest.raises(ModelMismatchError, match="expected model 1020, found 1120"):
        bus.connect()


@pytest.mark.parametrize(
    ("register", "si_value"),
    [
        ("LED", 1.0),  # 1 byte
        ("Profile_Velocity", 0.5),  # 4 bytes, rad/s through the reducer
        ("Goal_Current", -0.8),  # 2 bytes, signed, A
        ("Goal_Position", 0.3),  # 4 bytes, signed, rad
    ],
)
def test_write_then_read_round_trips_by_register_width(
    bus: DynamixelBus, register: str, si_value: float
) -> None:
    bus.write(register, "limb_1_pitch2", si_value)
    got = bus.read(register, "limb_1_pitch2")
    resolution = {"LED": 0, "Profile_Velocity": 0.0239 / 3.5, "Goal_Current": 0.00269,
                  "Goal_Position": 2 * math.pi / 4096 / 3.5}[register]
    assert got == pytest.approx(si_value, abs=resolution / 2 + 1e-12)


def test_conversion_applies_reduction_sign_and_offset(
    bus: DynamixelBus, chain: EmulatedChain
) -> None:
    bus.write("Goal_Position", "limb_1_pitch2", 0.5)  # sign -1, reduction 3.5
    horn_ticks = chain.register(23, "Goal_Position")
    assert horn_ticks == 2048 + round(-0.5 * 3.5 * 4096 / (2 * math.pi))
    bus.write("Goal_Position", "limb_0_yaw", 0.1)  # homing offset 0.1 rad: the centre tick
    assert chain.register(11, "Goal_Position") == 2048


def test_out_of_range_value_raises_before_sending(bus: DynamixelBus, chain: EmulatedChain) -> None:
    before = chain.register(11, "Profile_Velocity")
    chain.clear_exchanges()
    with pytest.raises(ValueError, match="Profile_Velocity"):
        bus.write("Profile_Velocity", "limb_0_yaw", 1e6)
    with pytest.raises(ValueError, match="Goal_Position"):
        bus.sync_write("Goal_Position", {"limb_0_yaw": 0.0, "limb_0_pitch1": float("nan")})
    assert chain.exchanges() == []
    assert chain.register(11, "Profile_Velocity") == before


def test_unknown_names_list_the_valid_ones(bus: DynamixelBus) -> None:
    with pytest.raises(UnknownNameError, match="limb_0_yaw"):
        bus.read("Present_Position", "limb_9_yaw")
    with pytest.raises(UnknownNameError, match="Present_Position"):
        bus.read("Present_Positon", "limb_0_yaw")


def test_sync_read_block_of_all_20_in_one_packet(
    bus: DynamixelBus, chain: EmulatedChain, motors: dict[str, MotorSpec]
) -> None:
    chain.clear_exchanges()
    state = bus.sync_read(PRESENT_STATE)
    exchanges = chain.exchanges()
    assert len(exchanges) == 1 and exchanges[0].instruction == 0x82
    assert set(state) == set(motors)
    for name, regs in state.items():
        assert regs["Present_Input_Voltage"] == pytest.approx(12.0)
        assert regs["Present_Temperature"] == pytest.approx(25.0, abs=1.0)
        assert regs["Present_Position"] == pytest.approx(motors[name].homing_offset_rad, abs=1e-3)


def test_sync_write_goals_moves_every_servo(
    bus: DynamixelBus, motors: dict[str, MotorSpec]
) -> None:
    goals = {n: 0.05 * (i % 5) - 0.1 + motors[n].homing_offset_rad for i, n in enumerate(motors)}
    bus.sync_write("Profile_Velocity", dict.fromkeys(motors, 0.0))
    bus.sync_write("Goal_Position", goals)
    bus.torque_enable()
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        present = bus.sync_read("Present_Position")
        if all(abs(present[n] - goals[n]) < 2e-3 for n in motors):
            break
        time.sleep(0.02)
    assert present == pytest.approx(goals, abs=2e-3)


def test_sync_write_block_profile_and_goal(bus: DynamixelBus, chain: EmulatedChain) -> None:
    bus.sync_write(GOAL_MOTION, {"limb_2_pitch1": {"Profile_Velocity": 0.2, "Goal_Position": 0.4}})
    bus.ping("limb_2_pitch1")  # a sync write has no reply: a round trip orders it before we look
    assert chain.register(32, "Goal_Position") == 2048 + round(0.4 * 3.5 * 4096 / (2 * math.pi))
    assert chain.register(32, "Profile_Velocity") == round(0.2 * 3.5 / (0.229 * 2 * math.pi / 60))


def test_eeprom_write_with_torque_on_is_an_access_error(
    bus: DynamixelBus, chain: EmulatedChain
) -> None:
    bus.torque_enable(["limb_0_pitch1"])
    with pytest.raises(InstructionError, match="access error"):
        bus.set_operating_mode("limb_0_pitch1", "extended_position")
    assert chain.register(12, "Operating_Mode") == 3
    with bus.torque_disabled(["limb_0_pitch1"]):
        bus.set_operating_mode("limb_0_pitch1", "extended_position")
    assert chain.register(12, "Operating_Mode") == 4
    assert chain.register(12, "Torque_Enable") == 1


def test_goal_outside_position_limits_is_a_limit_error(bus: DynamixelBus) -> None:
    bus.set_joint_limits("limb_0_yaw", -0.5, 0.7)
    assert bus.joint_limits("limb_0_yaw") == pytest.approx((-0.5, 0.7), abs=2e-3)
    with pytest.raises(InstructionError, match="data limit error"):
        bus.write("Goal_Position", "limb_0_yaw", 0.9)


def test_not_connected_is_a_clear_error(port: str, motors: dict[str, MotorSpec]) -> None:
    bus = DynamixelBus(port, 4_000_000, motors)
    with pytest.raises(Exception, match="not connected"):
        bus.read("Present_Position", "limb_0_yaw")


def test_bad_constructor_arguments(port: str) -> None:
    with pytest.raises(ValueError, match="share Dynamixel ID 11"):
        same = {"a": MotorSpec(11, "XM540-W270"), "b": MotorSpec(11, "XM540-W270")}
        DynamixelBus(port, 4_000_000, same)
    with pytest.raises(ValueError, match="unknown servo model"):
        DynamixelBus(port, 4_000_000, {"a": MotorSpec(11, "AX-12")})
    with pytest.raises(ValueError, match="baudrate"):
        DynamixelBus(port, 123, {"a": MotorSpec(11, "XM540-W270")})


def test_missing_device_is_a_bus_error(motors: dict[str, MotorSpec]) -> None:
    bus = DynamixelBus("/dev/does-not-exist", 4_000_000, motors)
    with pytest.raises(Exception, match="cannot open /dev/does-not-exist"):
        bus.connect()


def test_torque_disabled_restores_only_the_motors_that_had_torque(
    bus: DynamixelBus, chain: EmulatedChain
) -> None:
    bus.torque_enable(["limb_3_yaw"])
    with bus.torque_disabled(["limb_3_yaw", "limb_3_pitch1"]):
        assert chain.register(41, "Torque_Enable") == 0
        bus.write("Return_Delay_Time", "limb_3_yaw", 0.0)  # EEPROM: allowed now
        bus.write("Return_Delay_Time", "limb_3_pitch1", 0.0)
    assert chain.register(41, "Torque_Enable") == 1
    assert chain.register(42, "Torque_Enable") == 0
