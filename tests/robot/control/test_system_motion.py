"""RobotSystem on the emulated chain through the real dynamixel-sdk: swing, grip, base motion."""

from __future__ import annotations

import time

import numpy as np
import pytest

from robot.control import commands as cmd

pytestmark = pytest.mark.slow


def test_start_state_matches_the_simulated_world(sim):
    state = sim.state()
    assert state.running and state.torque_enabled and not state.faults
    assert state.gripping == ("limb_0", "limb_1", "limb_2", "limb_3")
    # the compliant chain sags a little under the robot's weight from where it was placed
    assert np.allclose(state.T_world_base, sim.world.base_pose_world(), atol=5e-3)
    truth = sim.world.foot_positions_world()
    for limb, telemetry in state.limbs.items():
        assert telemetry.contact and np.allclose(telemetry.foot_world, truth[limb], atol=5e-3)
    assert state.stability_margin_m > 0.1
    assert set(state.joints) == set(sim.description.motor_specs())
    later = sim.wait_for(state.sequence)
    assert later.sequence > state.sequence and later.timestamp_s >= state.timestamp_s
    with pytest.raises(ValueError):  # snapshots are read-only
        state.T_world_base[0, 0] = 2.0


def test_swing_reaches_the_foothold_and_grips_there(sim, release, settle, wait_until):
    release(sim, "limb_0")
    assert sim.world.grip_states()["limb_0"] == "open"
    T = sim.state().T_world_base
    start = sim.world.foot_positions_world()["limb_0"]
    target = start + 0.03 * T[:3, 0] - 0.01 * T[:3, 1]  # 3 cm up-slope, 1 cm inwards
    preview = sim.preview_foothold("limb_0", target, T[:3, 2])
    assert preview.feasible and preview.reachable and preview.code == "ok"
    assert preview.stability_margin_m is not None and preview.stability_margin_m > 0
    result = sim.submit(cmd.SetFoothold("limb_0", target, T[:3, 2]))
    assert result.accepted, result.message
    during = wait_until(sim, lambda s: s.primitive is not None, 2.0, "the swing to start")
    assert during.primitive.name == "swing" and during.primitive.limb == "limb_0"
    assert sim.submit(cmd.Grip("limb_0")).code == "busy"
    state = settle(sim, 15.0)
    assert state.last_event == "", state.last_event
    truth = sim.world.foot_positions_world()["limb_0"]
    assert np.linalg.norm(truth - target) < 0.004  # the simulated world's truth
    assert np.linalg.norm(np.array(state.limbs["limb_0"].foot_world) - target) < 0.004
    assert sim.submit(cmd.Grip("limb_0")).accepted
    state = wait_until(sim, lambda s: s.limbs["limb_0"].grip == "verified", 10.0, "the grip")
    assert sim.world.grip_states()["limb_0"] == "gripped"
    assert state.gripping == ("limb_0", "limb_1", "limb_2", "limb_3")
    assert np.allclose(state.T_world_base, sim.world.base_pose_world(), atol=2e-3)
    # the close stopped where the spines bit; standing there, the worm holds and the motor
    # draws (almost) nothing: a gripper kept stalled would heat for as long as the robot hangs
    held = wait_until(sim, lambda s: s.primitive is None, 5.0, "the grip to finish")
    time.sleep(0.2)
    assert abs(sim.state().joints["limb_0_gripper"].current_a) < 0.05, held.joints
    assert sim.state().limbs["limb_0"].grip == "verified"


def test_move_base_keeps_the_stance_feet_on_the_rock(sim, settle):
    feet_before = sim.world.foot_positions_world()
    base_before = sim.world.base_pose_world()
    up_slope = base_before[:3, 0]
    result = sim.submit(cmd.MoveBase(0.015 * up_slope))
    assert result.accepted, result.message
    state = settle(sim, 15.0)
    assert state.last_event == "", state.last_event
    moved = sim.world.base_pose_world()[:3, 3] - base_before[:3, 3]
    assert np.linalg.norm(moved - 0.015 * up_slope) < 0.002
    feet_after = sim.world.foot_positions_world()
    for limb in feet_before:
        assert np.linalg.norm(feet_after[limb] - feet_before[limb]) < 1e-6
    assert sim.world.grip_states() == dict.fromkeys(feet_before, "gripped")
    # the estimate fits the encoders' feet to where the robot believes it placed them, which
    # is its own estimate of the moment each grip closed (see the start-state test)
    assert np.allclose(state.T_world_base, sim.world.base_pose_world(), atol=2e-3)


def test_the_feet_the_encoders_show_stay_put_while_the_base_moves(
    sim, release, settle, wait_until
):
    """A limb placed by a swing carries its sag offset into the stance, where its servos then
    stand off their goals under load. A base move that dropped that standoff at its start made
    the servos race, and the encoders showed a foot sliding 12-13 mm (a false slip, seen on a
    loaded host). Over the move the drift the robot reports stays within a few millimetres."""
    release(sim, "limb_0")
    T = sim.state().T_world_base
    target = sim.world.foot_positions_world()["limb_0"] + 0.03 * T[:3, 0]
    assert sim.submit(cmd.SetFoothold("limb_0", target, T[:3, 2])).accepted
    wait_until(sim, lambda s: s.primitive is not None, 2.0, "the swing to start")
    settle(sim, 15.0)
    assert sim.submit(cmd.Grip("limb_0")).accepted
    wait_until(sim, lambda s: s.limbs["limb_0"].grip == "verified" and s.primitive is None,
               20.0, "the grip and its pull test")
    assert sim.submit(cmd.MoveBase(0.03 * T[:3, 0])).accepted
    worst = dict.fromkeys(cmd.LIMB_NAMES, 0.0)
    wait_until(sim, lambda s: s.primitive is not None, 5.0, "the base move to start")
    while (state := sim.state()).primitive is not None:
        for limb, telemetry in state.limbs.items():
            worst[limb] = max(worst[limb], telemetry.drift_m)
        time.sleep(0.005)
    state = settle(sim, 15.0)
    assert state.last_event == "", state.last_event
    assert max(worst.values()) < 0.004, worst
    assert all(limb.grip == "verified" for limb in state.limbs.values())


def test_the_power_the_robot_reports_is_what_the_servos_draw_and_peaks_pushing_the_base(
    sim, settle, wait_until
):
    """Telemetry's supply power comes from the measured currents and velocities (I²R, the work
    a driving motor delivers, standby); the world counts the same from its servos. Standing
    they agree; pushing the base up the wall the servos do work against gravity, and the draw
    rises above standing (the paper's peaks are in the base moves)."""
    def sample(seconds: float, while_moving: bool = False) -> tuple[list[float], list[float]]:
        belief, truth = [], []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            state = sim.state()
            if while_moving and state.primitive is None:
                break
            belief.append(state.total_power_w)
            truth.append(sim.chain.supply_power_w())
            time.sleep(0.01)
        return belief, truth

    standing, standing_truth = sample(1.0)
    assert 5.0 <= float(np.median(standing)) <= 30.0, standing
    assert float(np.median(standing)) == pytest.approx(float(np.median(standing_truth)), rel=0.2)
    T = sim.state().T_world_base
    assert sim.submit(cmd.MoveBase(0.03 * T[:3, 0])).accepted
    wait_until(sim, lambda s: s.primitive is not None, 5.0, "the base move to start")
    moving, moving_truth = sample(10.0, while_moving=True)
    settle(sim, 15.0)
    assert len(moving) > 10
    # the push: a draw above any standing figure, in belief and in truth alike
    assert max(moving) > max(standing) + 2.0, (max(moving), max(standing))
    assert max(moving_truth) > max(standing_truth) + 2.0
    assert np.percentile(moving, 90) == pytest.approx(np.percentile(moving_truth, 90), rel=0.3)


def test_jog_stops_by_itself_half_a_second_after_the_last_renewal(
    sim, release, wait_until, settled, at_rest
):
    release(sim, "limb_3")
    T = sim.state().T_world_base
    start = sim.world.foot_positions_world()["limb_3"]
    velocity = 0.02 * T[:3, 2]  # 2 cm/s straight off the wall
    assert sim.submit(cmd.JogLimb("limb_3", velocity)).accepted
    begun = time.monotonic()
    wait_until(sim, lambda s: s.primitive is not None and s.primitive.name == "jog", 1.0, "jog")
    ended = wait_until(sim, lambda s: s.primitive is None, 2.0, "the jog to expire")
    elapsed = time.monotonic() - begun
    assert 0.45 < elapsed < 0.9
    settled(sim)  # the servos catch up with the last goal...
    at_rest(sim)  # ...and the compliant chain settles on it
    moved = sim.world.foot_positions_world()["limb_3"] - start
    assert np.linalg.norm(moved - velocity * 0.5) < 0.003
    time.sleep(0.3)
    # it stays: within about two encoder ticks of the yaw at the foot (1.53 mrad x 0.3 m)
    assert np.linalg.norm(sim.world.foot_positions_world()["limb_3"] - start - moved) < 1e-3
    assert ended.limbs["limb_3"].grip == "open"


def test_renewed_jogs_keep_the_foot_moving(sim, release, wait_until, settled):
    release(sim, "limb_3")
    T = sim.state().T_world_base
    start = sim.world.foot_positions_world()["limb_3"]
    velocity = 0.02 * T[:3, 2]
    for _ in range(5):  # renewed every 0.2 s for 1 s
        assert sim.submit(cmd.JogLimb("limb_3", velocity)).accepted
        time.sleep(0.2)
    wait_until(sim, lambda s: s.primitive is None, 2.0, "the jog to expire")
    settled(sim)
    travelled = float((sim.world.foot_positions_world()["limb_3"] - start) @ T[:3, 2])
    assert 0.02 * 1.2 < travelled < 0.02 * 1.8  # ~1.5 s of motion: 1 s renewed + 0.5 s expiry


def test_stop_freezes_motion_and_keeps_every_grip_closed(sim, wait_until, settled, at_rest):
    up_slope = sim.world.base_pose_world()[:3, 0]
    assert sim.submit(cmd.MoveBase(0.02 * up_slope, duration_s=4.0)).accepted
    wait_until(sim, lambda s: s.primitive is not None, 2.0, "the base move")
    time.sleep(1.0)
    assert sim.submit(cmd.Stop()).accepted
    wait_until(sim, lambda s: s.primitive is None, 1.0, "the stop")
    settled(sim)
    frozen = at_rest(sim)  # the compliant chain settles on the goals the stop left
    frozen_world = sim.world.base_pose_world()
    assert frozen.primitive is None and frozen.torque_enabled
    # the robot's estimate is the world's within the compliant chain's sag (docs: 5 mm)
    assert np.linalg.norm(frozen.T_world_base[:3, 3] - frozen_world[:3, 3]) < 5e-3
    time.sleep(0.5)
    later = sim.state()
    for name, joint in later.joints.items():
        assert abs(joint.position_rad - frozen.joints[name].position_rad) < 2e-3, name
        assert joint.torque_enabled
    assert later.gripping == ("limb_0", "limb_1", "limb_2", "limb_3")
    assert sim.world.grip_states() == dict.fromkeys(later.limbs, "gripped")
    moved = float((sim.world.base_pose_world()[:3, 3] - frozen_world[:3, 3]) @ up_slope)
    assert abs(moved) < 1e-3  # in the world, the base stayed where the stop left it


def test_a_grip_closed_in_the_air_is_seen_holding_nothing(sim, release, settle, wait_until):
    release(sim, "limb_0")
    T = sim.state().T_world_base
    assert sim.submit(cmd.JogLimb("limb_0", 0.03 * T[:3, 2])).accepted  # 1.5 cm off the wall
    settle(sim, 2.0)
    assert sim.submit(cmd.Grip("limb_0")).accepted
    state = wait_until(sim, lambda s: s.limbs["limb_0"].grip == "slipped", 10.0, "the miss")
    assert not state.limbs["limb_0"].contact
    assert state.last_event.startswith("limb_0 closed on nothing")
    assert state.limbs["limb_0"].bite == "none" and state.limbs["limb_0"].pull_test is None
    assert sim.world.grip_states()["limb_0"] == "slipped"  # the simulated truth agrees
    assert state.gripping == ("limb_1", "limb_2", "limb_3")
    assert sim.submit(cmd.MoveBase(0.01 * T[:3, 0])).code == "too_few_grips"
    assert sim.submit(cmd.Release("limb_0")).accepted  # open it again to try elsewhere
    wait_until(sim, lambda s: s.limbs["limb_0"].grip == "open", 10.0, "limb_0 open")


def test_stop_during_a_release_closes_the_gripper_again(sim, wait_until):
    assert sim.submit(cmd.SelectSwingLimb("limb_1")).accepted
    assert sim.submit(cmd.Release("limb_1")).accepted
    wait_until(sim, lambda s: s.limbs["limb_1"].grip == "opening", 2.0, "opening")
    time.sleep(0.3)
    assert sim.submit(cmd.Stop()).accepted
    state = wait_until(sim, lambda s: s.limbs["limb_1"].grip == "verified", 20.0, "re-closed")
    assert state.gripping == ("limb_0", "limb_1", "limb_2", "limb_3")
    assert sim.world.grip_states()["limb_1"] == "gripped"
