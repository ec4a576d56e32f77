"""A grip's state from what the gripper servo measures (closure angle, current) and the pull
test's verdict: closed on nothing, weak bite, firm bite; only a passed pull test verifies."""

from __future__ import annotations

from robot.control._grip_belief import COUNTED_STATES, GRIP_STATES, GripBelief, GripThresholds

T = GripThresholds(open_rad=-1.2566, closed_rad=0.0, tolerance_rad=0.02, stop_current_a=1.15,
                   bite_current_a=0.18)


def _close(belief: GripBelief, currents: list[float]) -> str:
    """Close from open to the closed stop, with the given currents along the way, then stand
    there (the last current) for the readings a close is judged on."""
    belief.update("open", -1.2566, 0.0)
    positions = [-1.0 + 1.0 * k / (len(currents) - 1) for k in range(len(currents))]
    positions += [0.0] * T.closed_readings
    currents = currents + [currents[-1]] * T.closed_readings
    state = ""
    for position, current in zip(positions, currents, strict=True):
        state = belief.update("close", position, current)
    return state


def test_a_close_from_barely_open_is_judged_once_the_motor_pushes():
    """Stopped early in its opening, the gripper is still closed when it closes again: its
    first readings at the closed stop show no current yet, the bite follows."""
    belief = GripBelief("limb_0", T)
    belief.update("open", -0.01, 0.0)
    states = [belief.update("close", 0.0, 0.0) for _ in range(3)]
    states += [belief.update("close", 0.0, 0.5) for _ in range(T.closed_readings)]
    assert states[:3] == ["closing"] * 3
    assert states[-1] == "unverified" and belief.bite == "weak"


def test_closed_on_nothing_is_slipped_and_says_so():
    belief = GripBelief("limb_0", T)
    assert _close(belief, [0.0, 0.05, 0.02, 0.0, 0.01]) == "slipped"
    assert belief.bite == "none" and "closed on nothing" in belief.reason
    belief.pull_result(True, "no effect on a grip that is not closed on rock")
    assert belief.state == "slipped"  # a pull test cannot verify what never bit


def test_a_weak_bite_and_a_firm_bite_are_both_unverified_until_a_pull_test():
    weak = GripBelief("limb_1", T)
    assert _close(weak, [0.0, 0.1, 0.4, 0.6, 0.5]) == "unverified"
    assert weak.bite == "weak"
    firm = GripBelief("limb_2", T)
    firm.update("open", -1.2566, 0.0)
    assert firm.update("close", -0.6, 0.2) == "closing"
    assert firm.update("close", -0.3, 1.2) == "unverified"  # the stop current, short of closed
    assert firm.update("close", -0.3, 0.0) == "unverified"  # the worm holds: no current
    assert firm.bite == "firm"
    assert "unverified" not in COUNTED_STATES
    firm.pull_result(True, "15 N held")
    assert firm.state == "verified" and firm.pull_test == "passed"
    weak.pull_result(False, "no hold")
    assert weak.state == "slipped" and weak.pull_test == "failed"
    assert "pull test failed: no hold" in weak.reason


def test_opening_resets_the_grip_and_a_detected_slip_uncounts_it():
    belief = GripBelief("limb_3", T)
    _close(belief, [0.0, 0.3, 1.2, 0.0, 0.0])
    belief.pull_result(True, "held")
    belief.slipped("limb_3's grip slipped")
    assert belief.state == "slipped"
    assert belief.update("open", -0.6, 0.0) == "opening"
    assert belief.update("open", -1.25, 0.0) == "open"
    assert belief.bite is None and belief.pull_test is None


def test_a_grip_closed_at_start_up_is_unverified_and_the_vocabulary_is_one():
    belief = GripBelief("limb_0", T)
    assert belief.start(-0.01) == "unverified"
    assert "not yet pull-tested" in belief.reason
    assert GripBelief("limb_1", T).start(-1.2) == "open"
    assert set(GRIP_STATES) == {"open", "closing", "unverified", "verified", "slipped",
                                "opening"}
