"""RobotSystem under faults on the emulated chain: overloads, reboots, lost and bad replies,
and the release rules, all through the real dynamixel-sdk."""

from __future__ import annotations

import time

import numpy as np
import pytest

from robot.control import ControlSettings, SafetyLimits
from robot.control import commands as cmd
from robot.simulated import simulated_system

pytestmark = pytest.mark.slow

LIMB_1_PITCH1_ID = 22


def _still(sim, seconds=0.4, tolerance_rad=2e-3):
    before = sim.state().joint_positions()
    time.sleep(seconds)
    after = sim.state().joint_positions()
    return max(abs(after[n] - before[n]) for n in before) < tolerance_rad


def test_overload_mid_motion_stops_everything_and_a_reboot_recovers(
    sim, wait_until, settle, settled, at_rest
):
    up_slope = sim.world.base_pose_world()[:3, 0]
    assert sim.submit(cmd.MoveBase(0.02 * up_slope, duration_s=3.0)).accepted
    wait_until(sim, lambda s: s.primitive is not None, 2.0, "the base move")
    time.sleep(0.8)
    at_fault = sim.world.base_pose_world()[:3, 3]
    sim.chain.inject_overload(LIMB_1_PITCH1_ID)
    state = wait_until(sim, lambda s: "limb_1_pitch1" in s.faults, 2.0, "the fault report")
    # labelled from the register (read again until it answers), never "unknown bits"
    state = wait_until(sim, lambda s: s.faults.get("limb_1_pitch1") == ("overload",), 3.0,
                       "the register's label")
    state = wait_until(sim, lambda s: s.primitive is None, 1.0, "motion to stop")
    assert "servo fault on limb_1_pitch1" in state.last_event
    assert not state.joints["limb_1_pitch1"].torque_enabled
    settled(sim)  # the servos reach the goals they were last given...
    # ...and stay there once the closed chain has taken up the limp joint's share (the
    # compliant world settles over a few tenths of a second): the base move did not go on,
    # which would carry the base ~13 mm further up the slope in the move's remaining 2 s
    at_rest(sim)
    moved = float((sim.world.base_pose_world()[:3, 3] - at_fault) @ up_slope)
    assert abs(moved) < 3e-3
    state = sim.state()
    refused = sim.submit(cmd.MoveBase(0.01 * up_slope))
    assert refused.code == "fault" and "limb_1_pitch1" in refused.message
    assert sim.world.grip_states() == dict.fromkeys(state.limbs, "gripped")
    # limb_0, limb_2 and limb_3 grip and carry limb_1: the reboot may go ahead
    before_reboot = sim.state().joint_positions()
    result = sim.submit(cmd.RebootJoint("limb_1_pitch1"))
    assert result.accepted, result.message
    state = wait_until(sim, lambda s: not s.faults, 5.0, "the fault to clear")
    state = wait_until(sim, lambda s: "reboot of limb_1_pitch1 done" in s.last_event, 2.0, "done")
    assert state.joints["limb_1_pitch1"].torque_enabled
    # torque came back on the present position: the rebooted joint does not jump; the chain
    # takes up its share again, which moves the soft unreduced yaws back by the ~10-20 mrad
    # they gave when it went limp
    after_reboot = at_rest(sim).joint_positions()
    assert abs(after_reboot["limb_1_pitch1"] - before_reboot["limb_1_pitch1"]) < 3e-3
    assert max(abs(after_reboot[n] - before_reboot[n]) for n in before_reboot) < 0.03
    result = sim.submit(cmd.MoveBase(0.005 * up_slope))
    assert result.accepted, result.message
    settle(sim, 10.0)
    assert sim.world.grip_states() == dict.fromkeys(state.limbs, "gripped")


def test_a_stance_fault_during_a_swing_is_rebooted_into_the_stance_it_restores(
    sim, release, wait_until
):
    """limb_2 and limb_3 alone do not carry the robot, but limb_1 still grips: the reboot is
    the way back (test_system_recovery.py follows it to four grips)."""
    release(sim, "limb_0")
    sim.chain.inject_overload(LIMB_1_PITCH1_ID)
    wait_until(sim, lambda s: "limb_1_pitch1" in s.faults, 2.0, "the fault report")
    assert sim.submit(cmd.Release("limb_1")).code == "fault"
    result = sim.submit(cmd.RebootJoint("limb_1_pitch1"))
    assert result.accepted and "once its torque is back" in result.message


def test_a_fault_on_the_swing_limb_is_recovered_while_the_stance_carries_it(
    sim, release, wait_until
):
    release(sim, "limb_0")
    sim.chain.inject_overload(13)  # limb_0_pitch2
    wait_until(sim, lambda s: "limb_0_pitch2" in s.faults, 2.0, "the fault report")
    T = sim.state().T_world_base
    foot = np.array(sim.state().limbs["limb_0"].foot_world)
    refused = sim.submit(cmd.SetFoothold("limb_0", foot + 0.02 * T[:3, 0], T[:3, 2]))
    assert refused.code == "fault"
    result = sim.submit(cmd.RebootJoint("limb_0_pitch2"))
    assert result.accepted and "limb_1, limb_2, limb_3 carry the load" in result.message
    state = wait_until(sim, lambda s: not s.faults, 5.0, "the fault to clear")
    assert state.joints["limb_0_pitch2"].torque_enabled
    assert sim.world.grip_states() == {
        "limb_0": "open", "limb_1": "gripped", "limb_2": "gripped", "limb_3": "gripped"
    }


def test_dropped_and_corrupted_replies_are_survived(sim, settle):
    bus_thread = sim._bus_thread
    errors_before = bus_thread.state().stats.comm_errors
    feet_before = sim.world.foot_positions_world()
    base_before = sim.world.base_pose_world()
    up_slope = base_before[:3, 0]
    assert sim.submit(cmd.MoveBase(0.01 * up_slope, duration_s=2.0)).accepted
    time.sleep(0.3)
    sim.chain.drop_replies(15)
    time.sleep(0.3)
    sim.chain.corrupt_replies(15)
    time.sleep(0.2)
    sim.chain.drop_replies(5, servo_id=LIMB_1_PITCH1_ID)
    state = settle(sim, 10.0)
    assert bus_thread.state().stats.comm_errors > errors_before  # they did happen
    assert not state.faults and state.last_event == ""
    moved = sim.world.base_pose_world()[:3, 3] - base_before[:3, 3]
    assert np.linalg.norm(moved - 0.01 * up_slope) < 2e-3
    feet_after = sim.world.foot_positions_world()
    assert all(np.linalg.norm(feet_after[k] - feet_before[k]) < 1e-6 for k in feet_before)
    later = sim.wait_for(state.sequence)
    assert later.sequence > state.sequence and later.bus_age_s < 0.5


def test_release_refused_when_fewer_than_three_grips_would_remain(sim, release):
    release(sim, "limb_0")
    assert sim.submit(cmd.SelectSwingLimb("limb_1")).accepted
    refused = sim.submit(cmd.Release("limb_1"))
    assert refused.code == "too_few_grips"
    assert "2 grip(s)" in refused.message and "override" in refused.message
    time.sleep(0.3)
    state = sim.state()
    assert state.limbs["limb_1"].grip == "verified"
    assert sim.world.grip_states()["limb_1"] == "gripped"
    assert abs(state.joints["limb_1_gripper"].position_rad) < 0.02  # never started opening


def test_release_refused_without_enough_stability_margin(description, verified):
    strict = ControlSettings(
        release_closure=0.8, safety=SafetyLimits(min_stability_margin_m=0.6)
    )
    sim = simulated_system(description, settings=strict)
    try:
        verified(sim)
        assert sim.state().stability_margin_m > 0.6  # four grips hold with room to spare
        assert sim.submit(cmd.SelectSwingLimb("limb_2")).accepted
        refused = sim.submit(cmd.Release("limb_2"))
        assert refused.code == "stability" and "without limb_2" in refused.message
        time.sleep(0.3)
        assert sim.world.grip_states()["limb_2"] == "gripped"
        assert sim.state().limbs["limb_2"].grip == "verified"
    finally:
        sim.stop()


def test_torque_off_is_deliberate_and_refused_while_hanging(sim, wait_until):
    assert sim.submit(cmd.TorqueOff()).code == "not_confirmed"
    hanging = sim.submit(cmd.TorqueOff(confirm=True))  # on the wall: only if someone holds it
    assert hanging.code == "hanging" and "held_by_person" in hanging.message
    time.sleep(0.2)
    assert sim.state().torque_enabled
    assert sim.submit(cmd.TorqueOff(confirm=True, held_by_person=True)).accepted
    state = wait_until(sim, lambda s: "torque_off of every servo done" in s.last_event, 3.0,
                       "torque off")
    assert not state.torque_enabled
    assert not any(j.torque_enabled for j in state.joints.values())
    # (no person holds the simulated robot: its limbs sag, the world shows what the refusal
    # without held_by_person prevents)
    assert sim.submit(cmd.MoveBase((0.0, 0.005, 0.0))).code == "torque_off"
    assert sim.submit(cmd.TorqueOn()).accepted
    state = wait_until(sim, lambda s: s.torque_enabled, 3.0, "torque on")
    assert all(j.torque_enabled for j in state.joints.values())


def test_bad_input_is_refused_and_changes_nothing(sim):
    before = sim.state()
    assert sim.submit("move please").code == "bad_command"
    with pytest.raises(ValueError, match="limb_7"):
        sim.preview_foothold("limb_7", (0, 0, 0), (0, 0, 1))
    with pytest.raises(ValueError, match="finite"):
        sim.preview_foothold("limb_0", (np.nan, 0, 0), (0, 0, 1))
    assert sim.submit(cmd.SetFoothold("limb_0", (0, 0, 0), (0, 0, 1))).code == "limb_not_selected"
    assert sim.submit(cmd.RebootJoint("limb_0_elbow")).code == "unknown_joint"
    after = sim.state()
    assert after.swing_limb is None and after.primitive is None
    assert after.gripping == before.gripping


def test_a_silent_chain_stops_motion_until_it_answers_again(sim, wait_until, settle):
    up_slope = sim.world.base_pose_world()[:3, 0]
    assert sim.submit(cmd.MoveBase(0.02 * up_slope, duration_s=3.0)).accepted
    wait_until(sim, lambda s: s.primitive is not None, 2.0, "the base move")
    sim.chain.unplug(34)  # limb_2_wrist stops answering: every sync read fails
    state = wait_until(sim, lambda s: "bus" in s.faults, 4.0, "the silence to be noticed")
    assert state.primitive is None and "no fresh servo readings" in state.faults["bus"][0]
    refused = sim.submit(cmd.MoveBase(0.01 * up_slope))
    assert refused.code == "fault" and "bus" in refused.message
    sim.chain.replug(34)
    wait_until(sim, lambda s: not s.faults, 3.0, "fresh readings")
    result = sim.submit(cmd.MoveBase(0.005 * up_slope))
    assert result.accepted, result.message
    settle(sim, 10.0)
    assert sim.world.grip_states() == dict.fromkeys(state.limbs, "gripped")


def test_a_stopped_system_refuses_commands_and_says_it_stopped(sim):
    sim.stop()
    assert not sim.running
    result = sim.submit(cmd.Stop())
    assert result.code == "not_running" and not result.accepted
    state = sim.state()
    assert not state.running and state.primitive is None
