"""Motion primitives: small state machines the high-level controller runs, one step per tick.

A primitive owns some servos (by name) while it runs. Each ``step(now_s, measured)`` returns
goal positions [rad, joint side] for those servos; ``progress`` (0..1) and ``phase`` say how far
it is, ``finished`` that it is over and ``failure`` why, if it ended badly. They are pure code:
the inputs are the clock and the measured servo positions/currents, so they are unit-tested
without a bus.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot.control._trajectory import JointPath

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

UNSETTLED_PROGRESS = 0.999
"""Progress shown while a path's time is up but its joints have not yet arrived."""


@dataclass(frozen=True)
class ServoReading:
    """What a primitive may look at: one servo's present position [rad], current [A], the
    torque [N·m, joint side] that current stands for, and when the bus read it (``stamp_s``,
    ``time.monotonic()``; 0 when unknown)."""

    position_rad: float
    current_a: float = 0.0
    torque_nm: float = 0.0
    stamp_s: float = 0.0


class Primitive:
    """Base of every primitive; subclasses implement :meth:`step` and :meth:`progress`."""

    name: str = "primitive"

    def __init__(self, limb: str | None, servos: Sequence[str], start_s: float) -> None:
        self.limb = limb
        self.servos: tuple[str, ...] = tuple(servos)
        self.start_s = start_s
        self.finished = False
        self.failure: str | None = None
        self.phase = self.name

    def step(self, now_s: float, measured: Mapping[str, ServoReading]) -> dict[str, float]:
        """Goal positions [rad] for the servos this primitive owns, at ``now_s`` [s]."""
        raise NotImplementedError

    def progress(self, now_s: float) -> float:
        """How far along it is, 0..1."""
        raise NotImplementedError

    def _fail(self, reason: str) -> None:
        logger.warning("%s %s failed: %s", self.name, self.limb or "", reason)
        self.failure = reason
        self.finished = True


class JointPathPrimitive(Primitive):
    """Runs timed joint paths back to back (a swing's lift, transfer and descent; a base move).

    ``segments`` are ``(phase name, path)``; every path has one column per name in ``joints``.
    When the time is up it holds the goal (phase ``settling``) until every measured joint is
    within ``settle_tolerance_rad`` of it (beyond the deflection ``|torque| *
    compliance_rad_per_nm`` its load puts on a position-mode servo), so "finished" means
    arrived; after
    ``settle_timeout_s`` [s] without arriving it ends with a failure naming the worst joint.
    """

    def __init__(
        self,
        name: str,
        limb: str | None,
        joints: Sequence[str],
        segments: Sequence[tuple[str, JointPath]],
        start_s: float,
        *,
        settle_tolerance_rad: float = 0.01,
        compliance_rad_per_nm: Mapping[str, float] | None = None,
        settle_timeout_s: float = 3.0,
        goal_offset: Callable[[FloatArray], FloatArray] | None = None,
    ) -> None:
        if not segments:
            raise ValueError("a joint-path primitive needs at least one segment")
        for phase, path in segments:
            if path.waypoints.shape[1] != len(joints):
                raise ValueError(f"segment {phase!r} has {path.waypoints.shape[1]} joints, "
                                 f"expected {len(joints)}")
        self.name = name
        super().__init__(limb, joints, start_s)
        self.segments = list(segments)
        self.duration_s = sum(path.duration_s for _, path in self.segments)
        self.phase = self.segments[0][0]
        self.settle_tolerance_rad = settle_tolerance_rad
        self.compliance_rad_per_nm = dict(compliance_rad_per_nm or {})
        self.settle_timeout_s = settle_timeout_s
        self.goal_offset = goal_offset
        """Wanted angles -> what to add to the goals so a compliant servo lands on them (a
        free limb's sag, ``robot.control._sag``); None: the path's angles are the goals."""

    def _commanded(self, q: FloatArray) -> dict[str, float]:
        if self.goal_offset is not None:
            q = q + self.goal_offset(q)
        return dict(zip(self.servos, q.tolist(), strict=True))

    @property
    def goal(self) -> dict[str, float]:
        """The goals [rad] that end the last segment, by joint (offset included)."""
        return self._commanded(self.segments[-1][1].goal)

    def step(self, now_s: float, measured: Mapping[str, ServoReading]) -> dict[str, float]:
        elapsed = now_s - self.start_s
        for phase, path in self.segments:
            if elapsed <= path.duration_s:
                self.phase = phase
                q, _ = path.sample(max(elapsed, 0.0))
                return self._commanded(q)
            elapsed -= path.duration_s
        goal = self.goal
        errors = {  # a loaded servo stands off its goal by its load over its stiffness
            name: max(0.0, abs(measured[name].position_rad - q)
                      - abs(measured[name].torque_nm) * self.compliance_rad_per_nm.get(name, 0.0))
            for name, q in goal.items()
            if name in measured
        }
        worst = max(errors, key=errors.__getitem__) if errors else None
        if worst is None or errors[worst] <= self.settle_tolerance_rad:
            self.finished = True
        elif elapsed > self.settle_timeout_s:
            self._fail(f"{worst} is still {errors[worst]:.3f} rad from its goal "
                       f"{self.settle_timeout_s:.1f} s after the motion's end")
        else:
            self.phase = "settling"
        return goal

    def progress(self, now_s: float) -> float:
        """Fraction of the path's time elapsed; 1 only once the joints have arrived."""
        if self.finished:
            return 1.0
        if self.duration_s <= 0:
            return UNSETTLED_PROGRESS
        return min(max((now_s - self.start_s) / self.duration_s, 0.0), UNSETTLED_PROGRESS)


class JogPrimitive(Primitive):
    """Moves one foot at a reference velocity [m/s, B] until ``expiry_s`` after the last renewal.

    ``solve(foot_in_base, normal_in_base) -> q`` is the limb's IK; a target it cannot reach (it
    raises one of ``unreachable``) stops the foot at the last reachable point and says so in
    ``blocked`` while the jog runs on (the operator may steer back).
    """

    name = "jog"

    def __init__(
        self,
        limb: str,
        joints: Sequence[str],
        *,
        solve: Callable[[FloatArray, FloatArray], FloatArray],
        unreachable: type[Exception] | tuple[type[Exception], ...],
        foot_start_base: FloatArray,
        normal_base: FloatArray,
        velocity_base: FloatArray,
        start_s: float,
        expiry_s: float,
        goal_offset: Callable[[FloatArray], FloatArray] | None = None,
    ) -> None:
        super().__init__(limb, joints, start_s)
        self.goal_offset = goal_offset
        """As :attr:`JointPathPrimitive.goal_offset`: the free limb's sag, added to goals."""
        self._solve = solve
        self._unreachable = unreachable
        self.foot_base = np.asarray(foot_start_base, dtype=float).copy()
        self.normal_base = np.asarray(normal_base, dtype=float).copy()
        self.velocity_base = np.asarray(velocity_base, dtype=float).copy()
        self.expiry_s = expiry_s
        self.renewed_s = start_s
        self._last_s = start_s
        self._q: FloatArray | None = None
        self.blocked: str | None = None

    def renew(self, velocity_base: FloatArray, now_s: float) -> None:
        """A new reference velocity [m/s, B]; the jog runs another ``expiry_s`` from ``now_s``."""
        self.velocity_base = np.asarray(velocity_base, dtype=float).copy()
        self.renewed_s = now_s

    def step(self, now_s: float, measured: Mapping[str, ServoReading]) -> dict[str, float]:
        if self._q is None:
            self._q = np.array([measured[j].position_rad for j in self.servos])
        deadline = self.renewed_s + self.expiry_s
        moving_until = min(now_s, deadline)
        dt = max(moving_until - self._last_s, 0.0)
        self._last_s = max(self._last_s, moving_until)
        if dt > 0 and np.any(self.velocity_base):
            candidate = self.foot_base + self.velocity_base * dt
            try:
                self._q = np.asarray(self._solve(candidate, self.normal_base), dtype=float)
                self.foot_base = candidate
                self.blocked = None
            except self._unreachable as exc:
                self.blocked = str(exc)
        if now_s >= deadline:
            self.phase = "expired"
            self.finished = True
        q = self._q if self.goal_offset is None else self._q + self.goal_offset(self._q)
        return dict(zip(self.servos, q.tolist(), strict=True))

    def progress(self, now_s: float) -> float:
        """Fraction of the expiry window used since the last renewal."""
        if self.finished:
            return 1.0
        return min(max((now_s - self.renewed_s) / self.expiry_s, 0.0), 1.0)


class GripperPrimitive(Primitive):
    """Drives one gripper servo towards ``target_rad`` at ``speed_rad_s`` (joint side).

    Closing (``stop_current_a`` given) ends when the gripper is at the target or its current
    reaches ``stop_current_a`` (the spines have bitten): the goal is then held where it is, and
    the self-locking worm keeps the grip. Opening ends at the target. Either fails after
    ``timeout_s`` without arriving. With ``delay_s`` the gripper holds still that long first
    (phase ``unloading``: its limb hands its load to the others).
    """

    def __init__(
        self,
        name: str,
        limb: str,
        gripper: str,
        *,
        target_rad: float,
        speed_rad_s: float,
        tolerance_rad: float,
        start_s: float,
        stop_current_a: float | None = None,
        timeout_s: float | None = None,
        delay_s: float = 0.0,
    ) -> None:
        if speed_rad_s <= 0 or tolerance_rad <= 0:
            raise ValueError("gripper speed and tolerance must be > 0")
        if not (math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"delay_s must be >= 0, got {delay_s!r}")
        self.name = name
        super().__init__(limb, (gripper,), start_s)
        self.gripper = gripper
        self.target_rad = target_rad
        self.speed_rad_s = speed_rad_s
        self.tolerance_rad = tolerance_rad
        self.stop_current_a = stop_current_a
        self.timeout_s = timeout_s
        self._start_rad: float | None = None
        self._goal_rad: float | None = None
        self.delay_s = delay_s
        self._last_s = start_s
        self._held_rad: float | None = None

    def step(self, now_s: float, measured: Mapping[str, ServoReading]) -> dict[str, float]:
        reading = measured[self.gripper]
        if self._start_rad is None:
            self._start_rad = reading.position_rad
            self._goal_rad = reading.position_rad
            travel = abs(self.target_rad - self._start_rad)
            if self.timeout_s is None:
                self.timeout_s = 2.0 * travel / self.speed_rad_s + 2.0 + self.delay_s
        assert self._goal_rad is not None
        if now_s < self.start_s + self.delay_s:
            self.phase = "unloading"
            self._last_s = now_s
            return {self.gripper: self._goal_rad}
        if self.phase == "unloading":
            self.phase = self.name
        assert self._goal_rad is not None
        if self._held_rad is not None:
            return {self.gripper: self._held_rad}
        if self.stop_current_a is not None and abs(reading.current_a) >= self.stop_current_a:
            self._held_rad = reading.position_rad
            self.phase = "holding"
            self.finished = True
            return {self.gripper: self._held_rad}
        if abs(reading.position_rad - self.target_rad) <= self.tolerance_rad:
            self._held_rad = self.target_rad
            self.finished = True
            return {self.gripper: self._held_rad}
        dt = max(now_s - self._last_s, 0.0)
        self._last_s = now_s
        step = self.speed_rad_s * dt
        error = self.target_rad - self._goal_rad
        self._goal_rad += math.copysign(min(step, abs(error)), error)
        assert self.timeout_s is not None
        if now_s - self.start_s > self.timeout_s:
            self._fail(f"{self.gripper} did not reach {self.target_rad:.3f} rad "
                       f"(at {reading.position_rad:.3f} rad) within {self.timeout_s:.1f} s")
            self._held_rad = reading.position_rad
            return {self.gripper: self._held_rad}
        return {self.gripper: self._goal_rad}

    def progress(self, now_s: float) -> float:
        if self.finished:
            return 1.0
        if self._start_rad is None or self._goal_rad is None:
            return 0.0
        travel = self.target_rad - self._start_rad
        if abs(travel) < 1e-12:
            return 1.0
        return min(max((self._goal_rad - self._start_rad) / travel, 0.0), 1.0)
