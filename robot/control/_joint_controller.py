"""The joint controller: servo goals to the bus thread, servo state from it.

Goals pass a last safety clip before they leave (joint limits, and a cap on how far a goal may
move in one tick) as a pure function that returns what is actually sent. The servos are
configured here once at start (operating mode and position limits from the description,
unlimited profile so streamed goals are followed), with torque off as EEPROM writes need.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from concurrent.futures import Future

from robot._description import RobotDescription
from robot.bus import (
    BusError,
    BusThread,
    CommunicationError,
    DynamixelBus,
    JointStates,
    decode_hardware_error,
)

logger = logging.getLogger(__name__)


def clip_goals(
    goals_rad: Mapping[str, float],
    previous_rad: Mapping[str, float],
    limits_rad: Mapping[str, tuple[float, float]],
    max_step_rad: float,
) -> dict[str, float]:
    """The goals [rad] that may be sent: inside the limits, at most ``max_step_rad`` from the
    previous goal (servos without a previous goal or limits are only checked for NaN)."""
    sent: dict[str, float] = {}
    for name, goal in goals_rad.items():
        if not math.isfinite(goal):
            logger.warning("dropping a non-finite goal for %s", name)
            continue
        value = goal
        if name in limits_rad:
            lower, upper = limits_rad[name]
            value = min(max(value, lower), upper)
        if name in previous_rad:
            before = previous_rad[name]
            value = min(max(value, before - max_step_rad), before + max_step_rad)
        sent[name] = value
    return sent


def implausible_positions(
    positions_rad: Mapping[str, float],
    ranges_rad: Mapping[str, tuple[float, float]],
    slack_rad: float = 0.2,
) -> list[str]:
    """Servos whose reported position [rad] lies well outside where the robot can be.

    A reply that arrives after its timeout can be taken for the next one and decode to
    nonsense; such a reading must not reach the estimator or become a goal.
    """
    return [
        name
        for name, q in positions_rad.items()
        if name in ranges_rad
        and not (ranges_rad[name][0] - slack_rad <= q <= ranges_rad[name][1] + slack_rad)
    ]


def position_ranges(description: RobotDescription) -> dict[str, tuple[float, float]]:
    """Where each servo can be [rad]: joint limits, and the gripper's travel (worm wheel)."""
    ranges = dict(description.joint_limits())
    gripper = description.gripper
    ends = sorted((gripper.open_joint_rad, gripper.closed_joint_rad))
    for limb in description.limbs:
        ranges[limb.gripper_name] = (ends[0], ends[1])
    return ranges


def fault_flags(states: JointStates) -> dict[str, tuple[str, ...]]:
    """Servos with a latched hardware error, each with its decoded flags."""
    return {
        name: tuple(decode_hardware_error(status)) or ("hardware alert",)
        for name, status in states.faults.items()
        if status
    }


def configure_servos(bus: DynamixelBus, description: RobotDescription) -> None:
    """Operating modes and joint position limits from the description (torque-off servos only).

    A servo that already holds torque (a robot placed on the wall and holding) is left alone:
    its EEPROM cannot change without letting go.
    """
    for limb in description.limbs:
        for joint in limb.joints:
            if bus.read_raw("Torque_Enable", joint.name, raise_on_fault=False):
                logger.info("%s holds torque: its mode and limits are left as they are", joint.name)
                continue
            bus.set_operating_mode(joint.name, joint.operating_mode)
            if joint.operating_mode == "position":
                bus.set_joint_limits(joint.name, joint.lower_rad, joint.upper_rad)
        if not bus.read_raw("Torque_Enable", limb.gripper_name, raise_on_fault=False):
            bus.set_operating_mode(limb.gripper_name, "extended_position")


class JointController:
    """Sends every tick's goals to a :class:`~robot.bus.BusThread` and reads its snapshots.

    ``limits_rad`` are the joint limits goals are clipped to; ``max_step_rad`` caps one tick's
    goal change.
    """

    def __init__(
        self,
        thread: BusThread,
        limits_rad: Mapping[str, tuple[float, float]],
        max_step_rad: float,
        ranges_rad: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        self.thread = thread
        self.limits_rad = dict(limits_rad)
        self.ranges_rad = dict(ranges_rad or limits_rad)
        self.max_step_rad = max_step_rad
        self._sent: dict[str, float] = {}

    def states(self) -> JointStates:
        """The bus thread's latest snapshot."""
        return self.thread.state()

    def send(self, goals_rad: Mapping[str, float]) -> dict[str, float]:
        """Clip and queue the goals that changed; returns what was queued."""
        if not self._sent:
            self._sent = self.thread.goals()
        clipped = clip_goals(goals_rad, self._sent, self.limits_rad, self.max_step_rad)
        changed = {n: q for n, q in clipped.items() if self._sent.get(n) != q}
        if changed:
            try:
                self.thread.set_goals(changed)
            except ValueError as exc:
                logger.warning("goals refused by the bus: %s", exc)
                return {}
            self._sent.update(changed)
        return changed

    def resync(self, names: list[str] | None = None) -> None:
        """Forget what was sent (after a reboot or torque change the servo's goal moved)."""
        goals = self.thread.goals()
        for name in names if names is not None else list(goals):
            if name in goals:
                self._sent[name] = goals[name]

    def reboot(self, name: str) -> Future[None]:
        """Reboot one servo with restore (bus thread); its goal becomes its present position."""
        return self.thread.reboot(name)

    def torque_on(self) -> Future[None]:
        """Torque on everywhere at once, holding the present positions.

        One sync write turns every servo on in the same instant: enabled one by one, the
        first limb to hold would carry the whole robot for a moment (and its grip may slip).
        A servo that stays off (faulted) makes the future fail, naming it.
        """
        names = list(self.thread.names)
        thread = self.thread

        def enable(bus: DynamixelBus) -> None:
            present = bus.sync_read_with_alerts("Present_Position", names).values
            goals = {n: present[n]["Present_Position"] for n in names}
            odd = implausible_positions(goals, self.ranges_rad)
            if odd:
                raise CommunicationError("read Present_Position", odd, "implausible value", 1)
            bus.sync_write("Goal_Position", goals)
            thread.set_goals(goals)
            bus.sync_write("Torque_Enable", dict.fromkeys(names, 1.0))
            enabled = bus.sync_read_with_alerts("Torque_Enable", names).values
            off = [n for n in names if not enabled[n]["Torque_Enable"]]
            if off:
                raise BusError(f"torque stayed off on {', '.join(off)} (faulted?)")

        return self.thread.request(enable)

    def rearm_watchdog(self, watchdog_s: float) -> Future[None]:
        """Clear tripped servo watchdogs, arm them again and resend every goal.

        A servo that heard nothing for its watchdog period (unplugged, or the chain went
        silent) holds still and ignores goals until its watchdog is cleared.
        """
        thread = self.thread

        def rearm(bus: DynamixelBus) -> None:
            bus.set_watchdog(watchdog_s)
            thread.set_goals(thread.goals())

        return self.thread.request(rearm)

    def torque_off(self) -> Future[None]:
        """Torque off everywhere at once (one sync write)."""
        names = list(self.thread.names)
        return self.thread.request(
            lambda bus: bus.sync_write("Torque_Enable", dict.fromkeys(names, 0.0))
        )
