"""Fixtures for the controller tests: robots on the simulated wall (the description comes from
tests/robot/conftest.py).

The simulation runs in real time, so the system tests keep motions short: a release opens the
gripper to 80 % closure (below the 90 % at which the spines hold) rather than all the way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator

import pytest

import robot
from robot.control import ControlSettings, RobotState
from robot.control import commands as cmd
from robot.simulated import SimulatedRobotSystem, simulated_system

FAST = ControlSettings(release_closure=0.8)


def verified_at_start(system: SimulatedRobotSystem, timeout_s: float = 90.0) -> RobotState:
    """Wait for the start-up pull tests: every grip verified and nothing running."""
    deadline = time.monotonic() + timeout_s
    state = system.state()
    while time.monotonic() < deadline:
        state = system.state()
        if state.primitive is None and all(
            limb.grip == "verified" for limb in state.limbs.values()
        ):
            return state
        time.sleep(0.05)
    raise AssertionError(
        "the start-up pull tests did not verify all four grips: "
        + ", ".join(f"{k} {v.grip} ({v.grip_reason})" for k, v in state.limbs.items())
    )


@pytest.fixture
def verified() -> Callable[..., RobotState]:
    """``verified(system)``: wait for a system's start-up pull tests to verify every grip."""
    return verified_at_start


@pytest.fixture
def sim(description: robot.RobotDescription) -> Iterator[SimulatedRobotSystem]:
    """A started robot on the flat 60° wall, all four grips verified by their start-up pull
    tests; stopped afterwards."""
    system = simulated_system(description, settings=FAST)
    try:
        verified_at_start(system)
        yield system
    finally:
        system.stop()


WaitUntil = Callable[..., RobotState]


@pytest.fixture
def wait_until() -> WaitUntil:
    """``wait_until(system, predicate, timeout_s)``: poll snapshots until one satisfies it."""

    def wait(system: SimulatedRobotSystem, predicate: Callable[[RobotState], bool],
             timeout_s: float = 10.0, what: str = "condition") -> RobotState:
        deadline = time.monotonic() + timeout_s
        state = system.state()
        while time.monotonic() < deadline:
            state = system.state()
            if predicate(state):
                return state
            time.sleep(0.02)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; "
                             f"last event {state.last_event!r}, primitive {state.primitive}")

    return wait


@pytest.fixture
def release(wait_until: WaitUntil) -> Callable[[SimulatedRobotSystem, str], RobotState]:
    """Select and release a limb, and wait until its gripper is open."""

    def run(system: SimulatedRobotSystem, limb: str) -> RobotState:
        assert system.submit(cmd.SelectSwingLimb(limb)).accepted
        result = system.submit(cmd.Release(limb))
        assert result.accepted, result.message
        return wait_until(system, lambda s: s.limbs[limb].grip == "open", 10.0, f"{limb} open")

    return run


@pytest.fixture
def settle(wait_until: WaitUntil) -> Callable[..., RobotState]:
    """``settle(system, timeout_s)``: wait for a newer snapshot, then for no primitive running."""

    def run(system: SimulatedRobotSystem, timeout_s: float = 15.0) -> RobotState:
        start = system.state().sequence
        wait_until(system, lambda s: s.sequence > start + 1, 2.0, "a new snapshot")
        wait_until(system, lambda s: s.primitive is None, timeout_s, "the primitive to end")
        return wait_until(system, on_goal, 3.0, "the servos to reach their goals: "
                          + off_goal(system.state()))

    return run


_P_GAIN = 800  # the servos' factory Position P Gain
_PWM_FULL = 885.0


def _joint_stiffness_nm_per_rad(torque_limit_nm: float) -> float:
    """A position-mode servo's stiffness at the joint [N·m/rad]: its P controller asks full PWM
    (the stall torque) at 885 / (P / 128) ticks of error; the reducer's r² eta is already in
    the joint's stall torque once and in the angle once more (see robot/sim/_compliance.py)."""
    return torque_limit_nm * (_P_GAIN / 128.0) / _PWM_FULL * 4096.0 / (2.0 * math.pi)


def on_goal(state: RobotState, tolerance_rad: float = 2e-3) -> bool:
    """Every joint (not the grippers) is within ``tolerance_rad`` of its goal, plus the
    deflection its load puts on a compliant servo (``|torque| / stiffness``)."""
    return all(
        abs(joint.position_rad - joint.goal_rad)
        < tolerance_rad + 1.5 * abs(joint.torque_nm) / _joint_stiffness_nm_per_rad(
            joint.torque_limit_nm) * _reducer_factor(name)
        for name, joint in state.joints.items()
        if not name.endswith("_gripper")
    )


def _reducer_factor(name: str) -> float:
    """Joint deflection per horn-stiffness unit: 1 / r for the 3.5:1 joints, 1 for the yaw."""
    return 1.0 if name.endswith("_yaw") else 1.0 / 3.5


def off_goal(state: RobotState) -> str:
    """The joint farthest from its goal, for failure messages."""
    name, joint = max(
        ((n, j) for n, j in state.joints.items() if not n.endswith("_gripper")),
        key=lambda item: abs(item[1].position_rad - item[1].goal_rad),
    )
    return (f"{name} at {joint.position_rad:.4f} rad, goal {joint.goal_rad:.4f} rad, "
            f"{joint.torque_nm:.2f} N·m, torque {'on' if joint.torque_enabled else 'off'}")


@pytest.fixture
def settled(wait_until: WaitUntil) -> Callable[..., RobotState]:
    """``settled(system)``: wait until every joint has reached its goal."""

    def run(system: SimulatedRobotSystem) -> RobotState:
        return wait_until(system, on_goal, 3.0, "the servos to reach their goals")

    return run


@pytest.fixture
def at_rest() -> Callable[..., RobotState]:
    """``at_rest(system)``: wait until the joints stop moving (:func:`come_to_rest`)."""
    return come_to_rest


def come_to_rest(system: SimulatedRobotSystem, timeout_s: float = 3.0, window_s: float = 0.4,
                 tolerance_rad: float = 2e-3) -> RobotState:
    """Wait until no joint moves more than ``tolerance_rad`` over ``window_s``: the compliant
    chain takes a few tenths of a second to settle after its load changes (a stop, a limp
    joint), an encoder tick (1.5 mrad) at a time. Fails after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        before = system.state()
        time.sleep(window_s)
        after = system.state()
        moved = {name: abs(after.joints[name].position_rad - joint.position_rad)
                 for name, joint in before.joints.items()}
        worst = max(moved, key=moved.__getitem__)
        if moved[worst] < tolerance_rad:
            return after
        if time.monotonic() > deadline:
            raise AssertionError(f"the joints never came to rest: {worst} moved "
                                 f"{moved[worst]:.4f} rad in {window_s} s")
