"""The robot description: the TOML loads, matches the contract, and bad input is refused clearly."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from robot import (
    ConfigError,
    RobotDescription,
    UnknownNameError,
    load_robot_description,
    robot_description_from_dict,
)
from robot._description import DEFAULT_DESCRIPTION_PATH


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    return tomllib.loads(DEFAULT_DESCRIPTION_PATH.read_text())


def test_masses_match_the_paper(description: RobotDescription) -> None:
    assert description.base.mass_kg == pytest.approx(2.8)
    for limb in description.limbs:
        assert limb.masses.total_kg == pytest.approx(1.72)
        assert limb.masses.gripper_kg == pytest.approx(0.525)
    assert description.total_mass_kg == pytest.approx(9.7, abs=0.05)


def test_names_and_ids_follow_the_contract(description: RobotDescription) -> None:
    specs = description.motor_specs()
    assert len(specs) == 20
    for i in range(4):
        for k, suffix in enumerate(["yaw", "pitch1", "pitch2", "wrist", "gripper"]):
            assert specs[f"limb_{i}_{suffix}"].id == 10 * (i + 1) + k + 1
    assert len({s.id for s in specs.values()}) == 20
    assert [limb.mount_yaw_deg for limb in description.limbs] == [45.0, 135.0, 225.0, 315.0]


def test_servo_models_and_stall_torques(description: RobotDescription) -> None:
    specs = description.motor_specs()
    assert specs["limb_0_yaw"].model == "XM540-W270"
    assert specs["limb_0_pitch1"].reduction == 3.5
    assert specs["limb_3_wrist"].model == "XM430-W350"
    assert specs["limb_2_gripper"].model == "XM430-W350"
    assert specs["limb_2_gripper"].reduction == pytest.approx(25.0)
    # ~37 N·m before losses after the 3.5:1 reducer; the TOML's efficiency takes a little off
    assert 33.0 < description.stall_torque_joint_nm("limb_1_pitch2") <= 37.1
    assert description.stall_torque_joint_nm("limb_1_yaw") == pytest.approx(10.6)
    # the wrist pitch has the paper's 3.5:1 reducer too: ~13.6 N·m, not the bare servo's 4.1
    assert description.stall_torque_joint_nm("limb_1_wrist") == pytest.approx(4.1 * 3.5 * 0.95)
    assert specs["limb_3_wrist"].reduction == 3.5


def test_motor_spec_maps_the_nominal_stance_to_the_centre_tick(
    description: RobotDescription,
) -> None:
    specs = description.motor_specs()
    for limb in description.limbs:
        for joint, q in zip(limb.joints, limb.nominal_stance.as_array(), strict=True):
            assert specs[joint.name].joint_to_horn(float(q)) == pytest.approx(0.0, abs=1e-12)
            assert specs[joint.name].horn_to_joint(0.0) == pytest.approx(q)


def test_limits_accessible_per_joint(description: RobotDescription) -> None:
    limits = description.joint_limits()
    assert len(limits) == 16
    lo, hi = limits["limb_0_pitch2"]
    assert lo < hi < 0.0  # knee-up branch only
    assert description.joint("limb_0_pitch2").lower_rad == lo


def test_gripper_closure(description: RobotDescription) -> None:
    grip = description.gripper
    assert grip.closure_fraction(grip.closed_horn_rad) == 1.0
    assert grip.closure_fraction(grip.open_horn_rad) == 0.0
    assert grip.closure_fraction(grip.horn_for_closure(0.25)) == pytest.approx(0.25)
    assert grip.closure_fraction(grip.open_horn_rad - 5.0) == 0.0  # clipped
    # the bus reports the gripper through its MotorSpec: worm-wheel angle
    spec = description.motor_specs()["limb_0_gripper"]
    assert spec.horn_to_joint(grip.open_horn_rad) == pytest.approx(grip.open_joint_rad)
    assert spec.horn_to_joint(grip.closed_horn_rad) == pytest.approx(grip.closed_joint_rad)


def test_unknown_names_list_the_valid_ones(description: RobotDescription) -> None:
    with pytest.raises(UnknownNameError, match="limb_0_pitch1"):
        description.joint("limb_0_knee")
    with pytest.raises(UnknownNameError, match="limb_3"):
        description.limb("limb_7")
    assert description.limb(2) is description.limb("limb_2")


def test_missing_file_names_it(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(ConfigError, match="nope.toml"):
        load_robot_description(missing)


def test_bad_toml_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*not valid TOML"):
        load_robot_description(bad)


def _mutated(raw: dict[str, Any], path: list[Any], value: Any) -> dict[str, Any]:
    data = tomllib.loads(DEFAULT_DESCRIPTION_PATH.read_text())  # deep copy
    node: Any = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (["limbs", 0, "joints", 1, "id"], 99, r"id must be 12"),
        (["limbs", 0, "joints", 1, "model"], "XM999", r"not one of \['XM430-W350', 'XM540-W270'\]"),
        (["limbs", 0, "joints", 2, "lower_rad"], 0.5, r"must be below upper_rad"),
        (["limbs", 1, "name"], "limb_9", r"not one of \['limb_0'"),
        (["limbs", 0, "joints", 0, "name"], "limb_0_hip", r"joints must be exactly"),
        (["bus", "baudrate"], 12345, r"not one of \[9600"),
        (["bus", "watchdog_ms"], 30, r"multiple of 20"),
        (["gripper", "grip_closed_fraction"], 1.5, r"grip_closed_fraction"),
        (["limbs", 0, "joints", 0, "upper_rad"], 3.5, r"single-turn range"),
    ],
)
def test_invalid_descriptions_are_refused(
    raw: dict[str, Any], path: list[Any], value: Any, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        robot_description_from_dict(_mutated(raw, path, value))


def test_the_description_is_frozen(description: RobotDescription) -> None:
    with pytest.raises(ValueError):
        description.base.mass_kg = 1.0  # type: ignore[misc]
    assert description.base.mass_kg == pytest.approx(2.8)
