"""The control tables as data and the raw <-> SI conversion (pure functions, no port)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from robot.bus import MODELS, PRESENT_STATE, MotorSpec, ServoFault, decode_hardware_error
from robot.bus._port import usb_latency_timer_ms
from robot.bus._tables import block_span, model_table
from robot.bus._units import decode_bytes, encode_bytes, raw_to_si, si_to_raw

specs = st.builds(
    MotorSpec,
    id=st.just(11),
    model=st.sampled_from(sorted(MODELS)),
    reduction=st.sampled_from([1.0, 3.5, 25.0]),
    sign=st.sampled_from([1, -1]),
    homing_offset_rad=st.floats(-1.0, 1.0),
    efficiency=st.floats(0.5, 1.0),
)
writable = [r for r in model_table("XM540-W270").registers.values() if r.writable]


@given(spec=specs, data=st.data())
def test_raw_si_raw_round_trips_for_every_writable_register(
    spec: MotorSpec, data: st.DataObject
) -> None:
    reg = data.draw(st.sampled_from(writable))
    raw = data.draw(st.integers(reg.minimum, reg.maximum))
    if reg.unit == "time_20ms" and raw < 0:
        return  # -1 is the tripped-watchdog flag, never written as a time
    assert si_to_raw(reg, raw_to_si(reg, raw, spec), spec) == raw
    assert decode_bytes(reg, encode_bytes(reg, raw)) == raw


def test_model_figures() -> None:
    xm540, xm430 = model_table("XM540-W270"), model_table("XM430-W350")
    assert (xm540.model_number, xm430.model_number) == (1120, 1020)
    assert xm540.torque_constant_nm_per_a == pytest.approx(10.6 / 4.4)
    assert xm430.torque_constant_nm_per_a == pytest.approx(4.1 / 2.3)
    assert xm540.no_load_speed_rad_s == pytest.approx(30 * 2 * math.pi / 60)
    assert xm540.register("Return_Delay_Time").address == 9
    assert xm540.register("Homing_Offset").address == 20
    assert xm540.register("Moving").address == 122
    assert block_span(xm540, PRESENT_STATE) == (126, 21)
    with pytest.raises(KeyError, match="XM430-W350"):
        model_table("XL320")


def test_registers_do_not_overlap() -> None:
    for table in MODELS.values():
        regs = sorted(table.registers.values(), key=lambda r: r.address)
        for a, b in zip(regs, regs[1:], strict=False):
            assert a.end <= b.address, (a.name, b.name)


def test_position_conversion_goes_through_the_reducer() -> None:
    spec = MotorSpec(22, "XM540-W270", reduction=3.5, sign=-1, homing_offset_rad=0.2)
    reg = model_table("XM540-W270").register("Goal_Position")
    raw = si_to_raw(reg, 0.2 + 1.0, spec)  # one joint radian past the offset
    assert raw == 2048 - round(3.5 * 4096 / (2 * math.pi))
    current = model_table("XM540-W270").register("Present_Current")
    assert raw_to_si(current, 100, spec) == pytest.approx(-0.269)


def test_hardware_error_decoding_names_every_bit() -> None:
    assert decode_hardware_error(0) == []
    assert decode_hardware_error(0x25) == ["input voltage", "overheating", "overload"]
    assert decode_hardware_error(0x42) == ["unknown bits 0x42"]
    fault = ServoFault("limb_0_yaw", 0x30)
    assert fault.flags == ["electrical shock", "overload"]
    assert "limb_0_yaw" in str(fault) and "overload" in str(fault)


def test_usb_latency_timer_is_read_from_sysfs(tmp_path: Path) -> None:
    (tmp_path / "ttyUSB0").mkdir()
    (tmp_path / "ttyUSB0" / "latency_timer").write_text("16\n")
    assert usb_latency_timer_ms("/dev/ttyUSB0", str(tmp_path)) == 16
    assert usb_latency_timer_ms("/dev/pts/3", str(tmp_path)) is None
