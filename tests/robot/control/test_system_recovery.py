"""The ways back to four grips after a fault (docs/architecture.md, "Ways back"), through
RobotSystem on the emulated chain with injected overloads (real SDK, real bus)."""

from __future__ import annotations

import numpy as np
import pytest

from robot.control import commands as cmd

pytestmark = pytest.mark.slow

ALL_GRIPPED = dict.fromkeys(cmd.LIMB_NAMES, "gripped")  # the world's truth
ALL_VERIFIED = dict.fromkeys(cmd.LIMB_NAMES, "verified")  # the robot's belief, pull-tested
LIMB_1_PITCH1_ID = 22


def _v(vector) -> tuple[float, float, float]:
    return (float(vector[0]), float(vector[1]), float(vector[2]))


def _swing_back_and_grip(sim, foot, settle, wait_until):
    # a grip whose limb was limp is pull-tested again before it is counted on
    wait_until(sim, lambda s: s.primitive is None and all(
        s.limbs[limb].grip == "verified" for limb in ("limb_1", "limb_2", "limb_3")),
        40.0, "the stance grips verified")
    normal = sim.state().T_world_base[:3, 2]
    result = sim.submit(cmd.SetFoothold("limb_0", _v(foot), _v(normal)))
    assert result.accepted, result.message + str(
        {limb: (x.grip, x.grip_reason) for limb, x in sim.state().limbs.items()})
    # the snapshot of the tick before the swing still shows nothing running: wait for it
    wait_until(sim, lambda s: s.primitive is not None, 5.0, "the swing to start")
    wait_until(sim, lambda s: s.primitive is None, 15.0, "the swing to end")
    assert sim.submit(cmd.Grip("limb_0")).accepted
    wait_until(sim, lambda s: s.limbs["limb_0"].grip == "verified", 20.0,
               "limb_0's grip and its pull test")


def _release(sim, release, wait_until):
    """Release limb_0 and wait for the release to finish (a fault while a gripper still opens
    closes it again: that is a way back of its own, not the one tested here)."""
    release(sim, "limb_0")
    wait_until(sim, lambda s: s.primitive is None, 5.0, "the release to finish")


def _reboot(sim, joint, wait_until):
    result = sim.submit(cmd.RebootJoint(joint))
    assert result.accepted, result.message
    wait_until(sim, lambda s: joint not in s.faults, 5.0, f"{joint}'s fault to clear")
    return result


def test_a_stance_overload_the_others_cannot_carry_is_rebooted_into_its_stance(
    sim, release, settle, wait_until
):
    """limb_1 overloads while limb_0 swings: limb_2 and limb_3 alone cannot carry the robot
    (the swing limb may not move), but limb_1 still grips: the reboot puts it back into the
    stance limb_1, limb_2, limb_3, and then limb_0 swings back and grips."""
    foot = np.array(sim.state().limbs["limb_0"].foot_world)
    _release(sim, release, wait_until)
    sim.chain.inject_overload(LIMB_1_PITCH1_ID)
    wait_until(sim, lambda s: "limb_1_pitch1" in s.faults, 2.0, "the fault report")
    normal = sim.state().T_world_base[:3, 2]
    refused = sim.submit(cmd.SetFoothold("limb_0", _v(foot), _v(normal)))
    assert refused.code == "fault", refused.message
    assert "may move only while the healthy grips carry the robot" in refused.message
    # the world loaded limb_2 and limb_3 alone meanwhile: limb_2's wrist overloads too (the
    # cascade of the paper); every fault has its way back, whatever the order they came in
    for _ in range(6):
        faults = sorted(sim.state().faults)
        if not faults:
            break
        results = {joint: sim.submit(cmd.RebootJoint(joint)) for joint in faults}
        going = {joint for joint, r in results.items() if r.accepted}
        assert going, [r.message for r in results.values()]
        wait_until(sim, lambda s, g=going: not g & set(s.faults) or "failed" in s.last_event,
                   5.0, "the reboots to finish")
    _swing_back_and_grip(sim, foot, settle, wait_until)
    state = wait_until(sim, lambda s: not s.faults, 5.0, "no fault")
    assert {limb: x.grip for limb, x in state.limbs.items()} == ALL_VERIFIED
    assert sim.world.grip_states() == ALL_GRIPPED and not sim.world.fallen
