"""The unsafe requests of the outside fault-injection run, through RobotSystem on the emulated
chain (real SDK): each is refused with a reason, and the safe neighbour of each is accepted."""

from __future__ import annotations

import time

import numpy as np
import pytest

from robot.control import ControlSettings, SafetyLimits
from robot.control import commands as cmd
from robot.simulated import simulated_system
from tests.robot.control.conftest import verified_at_start
from tests.robot.control.test_terrain_checks import block_terrain, scored, wall_points

pytestmark = pytest.mark.slow


def _v(vector: np.ndarray) -> tuple[float, float, float]:
    return (float(vector[0]), float(vector[1]), float(vector[2]))


def test_a_foothold_inside_the_rock_is_refused_and_one_on_it_accepted(sim, release, wait_until):
    release(sim, "limb_0")
    state = sim.state()
    T = state.T_world_base
    up, normal = T[:3, 0], T[:3, 2]
    foot = np.array(state.limbs["limb_0"].foot_world)
    inside = foot + 0.02 * up - 0.10 * normal  # 10 cm into the wall
    refused = sim.submit(cmd.SetFoothold("limb_0", _v(inside), _v(normal)))
    assert refused.code == "inside_terrain", refused.message
    assert "cm inside the rock" in refused.message
    preview = sim.preview_foothold("limb_0", inside, normal)
    assert not preview.feasible and preview.code == "inside_terrain"
    time.sleep(0.2)
    assert sim.state().primitive is None  # nothing moved
    on = foot + 0.02 * up
    result = sim.submit(cmd.SetFoothold("limb_0", _v(on), _v(normal)))
    assert result.accepted, result.message
    wait_until(sim, lambda s: s.primitive is None, 15.0, "the swing to end")
    wall_height = float(sim.world.foot_positions_world()["limb_0"] @ normal)
    assert wall_height > -0.005  # the foot stands on the wall, not in it


def test_footholds_are_checked_against_the_scored_map_and_off_the_scan(description):
    """Previews only (nothing moves): a rock block by limb_0's foot; the same point is inside
    the block but on the bare wall beside it; a point far from the scan is unknown."""
    probe = simulated_system(description, scored(wall_points()), settings=ControlSettings())
    try:
        T = probe.state().T_world_base
        foot = np.array(probe.state().limbs["limb_0"].foot_world)
    finally:
        probe.stop()
    up, normal = T[:3, 0], T[:3, 2]
    target = foot + 0.04 * up  # on the wall plane
    x_u = (float(target[0]), float(target @ up))
    sim = simulated_system(description, block_terrain(x_u, 0.02), settings=ControlSettings())
    try:
        under = sim.preview_foothold("limb_0", target, normal)
        assert under.code == "inside_terrain" and "scanned rock" in under.reason
        on_top = sim.preview_foothold("limb_0", target + 0.05 * normal, normal)
        assert on_top.code not in {"inside_terrain", "off_scan"}, on_top.reason
        beside = sim.preview_foothold("limb_0", target - 0.06 * up, normal)
        assert beside.code not in {"inside_terrain", "off_scan"}, beside.reason
        off = sim.preview_foothold("limb_0", foot + 0.8 * up, normal)  # the scan ends at 0.45 m
        assert off.code == "off_scan" and "off the scanned terrain" in off.reason
    finally:
        sim.stop()


def test_a_base_move_into_the_wall_is_refused_with_the_clearance(sim):
    state = sim.state()
    normal = state.T_world_base[:3, 2]
    refused = sim.submit(cmd.MoveBase(_v(-0.07 * normal)))
    assert refused.code == "terrain_clearance", refused.message
    assert "2.0 cm clearance required" in refused.message
    time.sleep(0.2)
    assert sim.state().primitive is None
    result = sim.submit(cmd.MoveBase(_v(-0.03 * normal), duration_s=1.0))
    assert result.accepted, result.message


def test_a_base_move_onto_a_scanned_rock_is_refused(description):
    """A 5 cm rock block under the base: 3 cm toward the wall is fine on the bare wall, but
    would put the body within 0.5 cm of the block."""
    sim = simulated_system(description, block_terrain((0.0, 0.0), 0.06),
                           settings=ControlSettings())
    try:
        normal = sim.state().T_world_base[:3, 2]
        refused = sim.submit(cmd.MoveBase(_v(-0.03 * normal)))  # checked before anything else
        assert refused.code == "terrain_clearance", refused.message
        assert "cm of the rock" in refused.message
        assert "2.0 cm clearance required" in refused.message
        verified_at_start(sim)
        up = sim.state().T_world_base[:3, 0]
        result = sim.submit(cmd.MoveBase(_v(0.01 * up), duration_s=1.0))
        assert result.accepted, result.message  # along the wall, clear of the block
    finally:
        sim.stop()


def test_the_release_override_never_skips_the_stability_check(description, release):
    """Two diagonal grips keep a 3.8 cm margin at the nominal stance: under a 5 cm requirement
    the override is refused (today it lets go on the torque check alone)."""
    strict = ControlSettings(release_closure=0.8,
                             safety=SafetyLimits(min_stability_margin_m=0.05))
    sim = simulated_system(description, settings=strict)
    try:
        verified_at_start(sim)
        release(sim, "limb_0")
        assert sim.submit(cmd.SelectSwingLimb("limb_2")).accepted
        refused = sim.submit(cmd.Release("limb_2", override=True))
        assert refused.code == "stability", refused.message
        assert "even with the override" in refused.message and "limb_1, limb_3" in refused.message
        time.sleep(0.3)
        assert sim.state().limbs["limb_2"].grip == "verified"
        assert sim.world.grip_states()["limb_2"] == "gripped"
    finally:
        sim.stop()


def test_the_override_lets_go_where_two_grips_hold_and_never_where_they_do_not(sim, release):
    release(sim, "limb_0")
    assert sim.submit(cmd.SelectSwingLimb("limb_1")).accepted
    side = sim.submit(cmd.Release("limb_1", override=True))  # limb_2 + limb_3: one side
    assert side.code == "stability", side.message  # the torque check alone lets it go
    assert sim.submit(cmd.SelectSwingLimb("limb_2")).accepted
    diagonal = sim.submit(cmd.Release("limb_2", override=True))  # limb_1 + limb_3
    assert diagonal.accepted, diagonal.message
    assert "2 grip(s) remain" in diagonal.message and "stability margin" in diagonal.message


def test_torque_off_while_hanging_is_refused_on_the_measured_loads(sim, wait_until):
    time.sleep(1.0)  # a full window of measured joint torques: the stance limbs carry ~2 N·m
    assert max(abs(j.torque_nm) for j in sim.state().joints.values()) > 1.0
    refused = sim.submit(cmd.TorqueOff(confirm=True))
    assert refused.code == "hanging", refused.message
    assert "limb_0, limb_1, limb_2, limb_3 grip and carry its weight" in refused.message
    time.sleep(0.2)
    assert sim.state().torque_enabled
    with pytest.raises(ValueError, match="held_by_person must be true or false"):
        cmd.TorqueOff(confirm=True, held_by_person=1)  # type: ignore[arg-type]
    held = sim.submit(cmd.TorqueOff(confirm=True, held_by_person=True))
    assert held.accepted, held.message
    wait_until(sim, lambda s: not s.torque_enabled, 3.0, "torque off")
