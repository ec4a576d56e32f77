"""``BusThread``: the only thread that touches the port once started.

Each cycle: one sync write of the goals that changed (Goal_Position, or Profile_Velocity +
Goal_Position when a profile changed), then one sync read of the present state of every motor
(126..146), published as an immutable ``JointStates`` snapshot under a lock. Goals given between
cycles do not wait for the next one: ``set_goals`` wakes the thread, which sends them at once
(a sync write has no reply, ~0.3 ms of wire at 4 Mbit/s) and keeps its read schedule; the cycle
then has nothing left to write, so the bus carries no more writes than before, only sooner.
Everything else (reboot, torque, register writes) goes through a queue of requests with
futures, run between cycles (at once when the thread is idle), so asyncio code can
``await asyncio.wrap_future(thread.reboot(name))`` without ever touching the SDK. Servo faults
and communication errors are reported in the snapshot, never raised out of the loop.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Future
from dataclasses import dataclass, replace
from itertools import islice
from types import MappingProxyType
from typing import Any, TypeVar

from robot.bus._bus import DynamixelBus
from robot.bus._errors import (
    ALERT_STATUS_UNREAD,
    BusError,
    CommunicationError,
    decode_hardware_error,
)
from robot.bus._tables import GOAL_MOTION, PRESENT_STATE, RegisterBlock
from robot.bus._units import si_to_raw

logger = logging.getLogger(__name__)

T = TypeVar("T")

STATUS_READ_TRIES = 3
"""Tries of a faulted servo's first Hardware Error Status read (then one per cycle)."""

_LIMITS = RegisterBlock("position_limits", ("Max_Position_Limit", "Min_Position_Limit"))


@dataclass(frozen=True)
class CycleStats:
    """How the loop keeps time. ``rate_hz`` is measured over the last ``window`` cycles."""

    cycles: int
    rate_hz: float
    last_period_s: float
    last_io_s: float
    overruns: int
    comm_errors: int
    watchdog_rearms: int


@dataclass(frozen=True)
class JointStates:
    """One snapshot of every motor, SI units, joint side of the reducers.

    ``faults`` maps each motor to its Hardware Error Status (0 = healthy). ``stale`` is True when
    the last sync read failed and the values are from ``timestamp_s`` of an earlier cycle.
    """

    timestamp_s: float
    positions_rad: Mapping[str, float]
    velocities_rad_s: Mapping[str, float]
    currents_a: Mapping[str, float]
    torques_nm: Mapping[str, float]
    temperatures_c: Mapping[str, float]
    voltages_v: Mapping[str, float]
    faults: Mapping[str, int]
    stale: bool
    stats: CycleStats

    @property
    def voltage_v(self) -> float:
        """Lowest input voltage on the chain [V] (what a sagging battery shows first)."""
        return min(self.voltages_v.values()) if self.voltages_v else math.nan

    @property
    def faulted(self) -> list[str]:
        """Motors whose Hardware Error Status is non-zero."""
        return [n for n, status in self.faults.items() if status]


def _frozen(d: dict[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(d))


class BusThread:
    """Runs ``bus`` at ``rate_hz`` in its own thread.

    Parameters
    ----------
    bus : a connected ``DynamixelBus``; after ``start()`` only this thread uses it.
    rate_hz : control-cycle rate [Hz].
    watchdog_s : Bus Watchdog set on every servo at start [s]: if this thread dies, the servos
        stop (and keep holding) after this long. 0 leaves it off.
    """

    def __init__(self, bus: DynamixelBus, rate_hz: float = 200.0, *, watchdog_s: float = 0.1):
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"rate_hz must be in (0, 1000], got {rate_hz}")
        if watchdog_s and watchdog_s < 2.0 / rate_hz:
            raise ValueError(f"watchdog_s {watchdog_s} is shorter than two cycles at {rate_hz} Hz")
        self.bus = bus
        self.rate_hz = rate_hz
        self.watchdog_s = watchdog_s
        self.names = list(bus.motors)
        self._lock = threading.Lock()
        self._requests: queue.Queue[tuple[Callable[[DynamixelBus], Any], Future[Any]]] = (
            queue.Queue()
        )
        self._goal_rad: dict[str, float] = {}
        self._profile_rad_s: dict[str, float] = {}
        self._dirty: set[str] = set()
        self._profile_dirty = False
        self._limits_rad: dict[str, tuple[float, float]] = {}
        self._snapshot: JointStates | None = None
        self._faults: dict[str, int] = dict.fromkeys(self.names, 0)
        self._stop = threading.Event()
        self._wake = threading.Event()  # set by set_goals, request and stop: work to do now
        self._thread: threading.Thread | None = None
        self._starts: deque[float] = deque(maxlen=100_000)
        self._cycles = 0
        self._overruns = 0
        self._comm_errors = 0
        self._watchdog_rearms = 0
        self._rearm_pending = False
        self._rearm_retry_at = 0.0
        self._window = max(10, int(rate_hz))

    # ---- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        """Read the initial state and limits (in the caller's thread), then start the loop."""
        if self._thread is not None:
            return
        bus = self.bus
        if not bus.is_connected:
            raise BusError("BusThread.start: the bus is not connected")
        if self.watchdog_s:
            bus.set_watchdog(self.watchdog_s)
        limits = bus.sync_read(_LIMITS)
        modes = bus.sync_read("Operating_Mode")
        for n in self.names:
            if modes[n] == 3:  # position mode: the servo refuses goals outside its limits
                a, b = limits[n]["Min_Position_Limit"], limits[n]["Max_Position_Limit"]
                self._limits_rad[n] = (min(a, b), max(a, b))
        self._profile_rad_s = dict(bus.sync_read("Profile_Velocity"))
        self._goal_rad = dict(bus.sync_read("Goal_Position"))
        self._read_state()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="bus-thread", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the loop, fail pending requests, and switch the watchdog off (torque stays)."""
        if self._thread is None:
            return
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        self._fail_pending(BusError("BusThread stopped"))
        if self.watchdog_s and self.bus.is_connected:
            try:
                self.bus.set_watchdog(0.0)
            except BusError as exc:
                logger.warning("could not switch the watchdog off: %s", exc)

    def __enter__(self) -> BusThread:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        """Whether the loop thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    # ---- what other threads call ---------------------------------------------------------
    def state(self) -> JointStates:
        """The latest snapshot (immutable; safe to keep)."""
        with self._lock:
            assert self._snapshot is not None, "start() publishes the first snapshot"
            return self._snapshot

    def set_goals(
        self,
        positions_rad: Mapping[str, float],
        profile_velocities_rad_s: Mapping[str, float] | None = None,
    ) -> None:
        """Queue goal positions [rad] (and profile velocities [rad/s], 0 = max) for the next cycle.

        Checked here, in the caller's thread: unknown names, NaN, values outside the register
        range or the servo's position limits raise ValueError and change nothing.
        """
        velocities = dict(profile_velocities_rad_s or {})
        for n, q in positions_rad.items():
            self._check_goal(n, q)
        for n, v in velocities.items():
            self.bus.motor(n)
            si_to_raw(self.bus.register("Profile_Velocity", n), v, self.bus.motors[n])
        with self._lock:
            for n, q in positions_rad.items():
                self._goal_rad[n] = float(q)
                self._dirty.add(n)
            for n, v in velocities.items():
                if self._profile_rad_s.get(n) != v:
                    self._profile_rad_s[n] = float(v)
                    self._profile_dirty = True
                self._dirty.add(n)
        if positions_rad or velocities:
            self._wake.set()

    def _check_goal(self, name: str, q: float) -> None:
        motor = self.bus.motor(name)
        si_to_raw(self.bus.register("Goal_Position", name), q, motor)
        lim = self._limits_rad.get(name)
        if lim is not None and not lim[0] - 1e-9 <= q <= lim[1] + 1e-9:
            raise ValueError(
                f"{name}: goal {q:.4f} rad outside the servo's limits [{lim[0]:.4f}, {lim[1]:.4f}]"
            )

    def goals(self) -> dict[str, float]:
        """The goal positions [rad] the thread holds (last sent or queued)."""
        with self._lock:
            return dict(self._goal_rad)

    def request(self, fn: Callable[[DynamixelBus], T]) -> Future[T]:
        """Run ``fn(bus)`` in the bus thread between cycles; its result or error in the future."""
        future: Future[T] = Future()
        if not self.running:
            future.set_exception(BusError("BusThread is not running"))
            return future
        self._requests.put((fn, future))
        self._wake.set()  # served now, between cycles, not after the next one
        return future

    def reboot(self, name: str, *, torque_on: bool = True) -> Future[None]:
        """Reboot ``name`` with restore (see ``DynamixelBus.reboot``); its goal becomes the
        present position."""
        self.bus.motor(name)

        def do(bus: DynamixelBus) -> None:
            bus.reboot(name, torque_on=torque_on)
            present = bus.read("Present_Position", name)
            with self._lock:
                self._goal_rad[name] = present
                self._dirty.discard(name)
                self._faults[name] = 0

        return self.request(do)

    def torque_enable(self, names: Iterable[str] | None = None) -> Future[None]:
        """Torque on (goal first set to the present position, so nothing jumps)."""
        chosen = list(self.names if names is None else names)

        def do(bus: DynamixelBus) -> None:
            present = bus.sync_read("Present_Position", chosen)
            bus.sync_write("Goal_Position", present)
            with self._lock:
                self._goal_rad.update(present)
                self._dirty.difference_update(chosen)
            bus.torque_enable(chosen)

        return self.request(do)

    def torque_disable(self, names: Iterable[str] | None = None) -> Future[None]:
        """Torque off: deliberate (a limb without torque sags; grippers hold by their worm)."""
        chosen = list(self.names if names is None else names)
        return self.request(lambda bus: bus.torque_disable(chosen))

    def write(self, register: str, name: str, value: float) -> Future[None]:
        """A one-off register write [SI] in the bus thread."""
        reg = self.bus.register(register, name)
        si_to_raw(reg, value, self.bus.motors[name])  # ValueError now, in the caller's thread
        return self.request(lambda bus: bus.write(register, name, value))

    def cycle_starts(self) -> list[float]:
        """Start times [s, monotonic] of the recent cycles (for benchmarks)."""
        with self._lock:
            return list(self._starts)

    # ---- the loop ------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        deadline = time.monotonic()
        previous = deadline
        while not self._stop.is_set():
            start = time.monotonic()
            with self._lock:
                self._starts.append(start)
            if self.watchdog_s and ((self._rearm_pending and start >= self._rearm_retry_at)
                                    or start - previous > 0.8 * self.watchdog_s):
                self._rearm_watchdog(start - previous)
            previous = start
            try:
                self._cycle()
            except Exception:  # never let one bad cycle end the loop that holds the robot
                self._comm_errors += 1
                logger.exception("bus cycle failed")
            self._serve_requests()
            deadline += period
            now = time.monotonic()
            if now > deadline:
                if now - deadline > period:
                    self._overruns += 1
                    deadline = now
                continue
            self._idle_until(deadline)

    def _idle_until(self, deadline: float) -> None:
        """Sleep until ``deadline``; goals and requests given meanwhile are handled the moment
        they come (a torque-off waits for no cycle)."""
        while not self._stop.is_set():
            left = deadline - time.monotonic()
            if left <= 0 or not self._wake.wait(left):
                return
            self._wake.clear()
            if self._stop.is_set():
                return
            self._send_goals()
            self._serve_requests()

    def _send_goals(self) -> None:
        try:
            self._write_goals()
        except BusError as exc:
            self._comm_errors += 1
            logger.warning("goal write failed (resent next cycle): %s", exc)

    def _rearm_watchdog(self, gap_s: float) -> None:
        """After a gap near the watchdog period the servos may have stopped (and now refuse
        goals): clear and re-arm their watchdog and resend every goal."""
        if not self._rearm_pending:
            logger.warning("bus thread stalled %.0f ms: re-arming the servo watchdogs",
                           gap_s * 1e3)
        try:
            self.bus.set_watchdog(self.watchdog_s, retries=1)
        except BusError as exc:  # a starved host loses replies: try again next cycle (#9)
            self._comm_errors += 1
            if not self._rearm_pending:
                logger.warning("re-arming the watchdog failed (retried every cycle): %s", exc)
            self._rearm_pending = True
            self._rearm_retry_at = time.monotonic() + 0.05  # the bus must serve its cycles too
            return
        if self._rearm_pending:
            logger.info("servo watchdogs re-armed after retrying")
        self._rearm_pending = False
        self._watchdog_rearms += 1
        with self._lock:
            self._dirty.update(self._goal_rad)

    def _cycle(self) -> None:
        io_start = time.monotonic()
        self._send_goals()
        self._cycles += 1
        self._read_state(io_start)

    def _write_goals(self) -> None:
        with self._lock:
            if not self._dirty:
                return
            names = sorted(self._dirty, key=self.names.index)
            goals = {n: self._goal_rad[n] for n in names}
            profiles = {n: self._profile_rad_s.get(n, 0.0) for n in names}
            with_profile = self._profile_dirty
            self._dirty.clear()
            self._profile_dirty = False
        try:
            if with_profile:
                block = {
                    n: {"Profile_Velocity": profiles[n], "Goal_Position": goals[n]} for n in names
                }
                self.bus.sync_write(GOAL_MOTION, block, retries=0)
            else:
                self.bus.sync_write("Goal_Position", goals, retries=0)
        except BusError:
            with self._lock:  # not sent: send again next cycle (unless superseded meanwhile)
                self._dirty.update(names)
                self._profile_dirty = self._profile_dirty or with_profile
            raise

    def _read_state(self, io_start: float | None = None) -> None:
        io_start = time.monotonic() if io_start is None else io_start
        try:
            # No retry inside the cycle: a timeout must not eat several periods; the next
            # cycle is the retry, and this one is published as stale.
            result = self.bus.sync_read_with_alerts(PRESENT_STATE, self.names, retries=0)
        except (CommunicationError, BusError) as exc:
            self._comm_errors += 1
            logger.debug("state read failed: %s", exc)
            self._publish_stale(io_start)
            return
        for n in self.names:
            if n in result.alerts:
                status = self._faults.get(n, 0)
                if not status or status == ALERT_STATUS_UNREAD:
                    self._faults[n] = self._fault_status(n, first=not status)
            else:
                self._faults[n] = 0
        values = result.values
        torques = {n: self.bus.joint_torque_nm(n, values[n]["Present_Current"]) for n in self.names}
        snapshot = JointStates(
            timestamp_s=time.monotonic(),
            positions_rad=_frozen({n: v["Present_Position"] for n, v in values.items()}),
            velocities_rad_s=_frozen({n: v["Present_Velocity"] for n, v in values.items()}),
            currents_a=_frozen({n: v["Present_Current"] for n, v in values.items()}),
            torques_nm=_frozen(torques),
            temperatures_c=_frozen({n: v["Present_Temperature"] for n, v in values.items()}),
            voltages_v=_frozen({n: v["Present_Input_Voltage"] for n, v in values.items()}),
            faults=_frozen(self._faults),
            stale=False,
            stats=self._stats(io_start),
        )
        with self._lock:
            self._snapshot = snapshot

    def _fault_status(self, name: str, *, first: bool) -> int:
        """The Hardware Error Status of a servo that raised its alert, or
        :data:`ALERT_STATUS_UNREAD` while the register does not answer.

        The first read gets :data:`STATUS_READ_TRIES` tries; after that, one try per cycle
        until it answers (bounded: a servo that never answers costs one exchange a cycle), so
        the label comes from the register, never from a lost reply.
        """
        tries = STATUS_READ_TRIES if first else 1
        try:
            status = self.bus.hardware_error_status(name, retries=tries - 1)
        except BusError as exc:
            if first:
                logger.warning("%s raised its hardware alert; its status read failed (%s): "
                               "reading it again each cycle", name, exc)
            return ALERT_STATUS_UNREAD
        if not status:  # the alert without a bit: a reply raced the latch; read again
            return ALERT_STATUS_UNREAD
        logger.warning("%s faulted: Hardware Error Status 0x%02X (%s)", name, status,
                       ", ".join(decode_hardware_error(status)))
        return status

    def _publish_stale(self, io_start: float) -> None:
        with self._lock:
            old = self._snapshot
        if old is None:
            raise BusError("BusThread: the first state read failed")
        new = replace(old, stale=True, stats=self._stats(io_start))
        with self._lock:
            self._snapshot = new

    def _stats(self, io_start: float) -> CycleStats:
        with self._lock:  # only the last window: the deque holds up to 100 000 starts
            starts = list(islice(reversed(self._starts), self._window))[::-1]
        rate = (len(starts) - 1) / (starts[-1] - starts[0]) if len(starts) > 1 else 0.0
        last_period = starts[-1] - starts[-2] if len(starts) > 1 else 0.0
        return CycleStats(
            cycles=self._cycles,
            rate_hz=rate,
            last_period_s=last_period,
            last_io_s=time.monotonic() - io_start,
            overruns=self._overruns,
            comm_errors=self._comm_errors,
            watchdog_rearms=self._watchdog_rearms,
        )

    def _serve_requests(self) -> None:
        while True:
            try:
                fn, future = self._requests.get_nowait()
            except queue.Empty:
                return
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn(self.bus))
            except BaseException as exc:  # handed to the caller, never kills the loop
                future.set_exception(exc)

    def _fail_pending(self, exc: BaseException) -> None:
        while True:
            try:
                _, future = self._requests.get_nowait()
            except queue.Empty:
                return
            if future.set_running_or_notify_cancel():
                future.set_exception(exc)
