"""The supply power the robot counts for a servo from what it measures (_snapshot.py)."""

from __future__ import annotations

import math

import pytest

from robot.control._snapshot import servo_efficiencies, servo_supply_power_w


def test_holding_still_costs_the_winding_loss_and_the_standby() -> None:
    assert servo_supply_power_w(1.5, 0.04, 2.7) == pytest.approx(1.5**2 * 2.7 + 12.0 * 0.04)


def test_a_motor_that_drives_its_joint_pays_for_the_work_through_its_reducer() -> None:
    still = servo_supply_power_w(1.5, 0.04, 2.7)
    driving = servo_supply_power_w(1.5, 0.04, 2.7, torque_nm=6.0, velocity_rad_s=0.5,
                                   efficiency=0.75)
    assert driving - still == pytest.approx(6.0 * 0.5 / 0.75)
    # both signs reversed is the same work; a joint pushed back gives nothing back
    assert servo_supply_power_w(1.5, 0.04, 2.7, torque_nm=-6.0, velocity_rad_s=-0.5,
                                efficiency=0.75) == pytest.approx(driving)
    assert servo_supply_power_w(1.5, 0.04, 2.7, torque_nm=6.0, velocity_rad_s=-0.5,
                                efficiency=0.75) == pytest.approx(still)


def test_an_unknown_current_counts_the_standby_only() -> None:
    assert servo_supply_power_w(math.nan, 0.04, 2.7, torque_nm=math.nan,
                                velocity_rad_s=1.0) == pytest.approx(0.48)


def test_the_reducers_efficiency_is_the_descriptions(description) -> None:
    efficiency = servo_efficiencies(description)
    assert set(efficiency) == set(description.motor_specs())
    pitch = description.joint("limb_0_pitch1")
    assert efficiency["limb_0_pitch1"] == pitch.efficiency < 1.0  # the 3.5:1 planetary
    assert efficiency["limb_0_yaw"] == description.joint("limb_0_yaw").efficiency
