"""``RobotSystem``: the facade the server uses. It owns the bus thread and the control loop.

The control loop reads the bus thread's latest servo snapshot, updates the state estimate
(base pose, grip states, faults), runs the high-level controller one tick and hands the goals to
the joint controller; then it publishes an immutable :class:`RobotState`. ``submit`` checks a
command synchronously against the latest estimate under the same lock and returns at once; it
never waits on the bus. An accepted command wakes the loop for a tick at once (and the tick's
goals wake the bus thread), so a command's first goals reach the servos within about a
millisecond instead of waiting out two free-running 5 ms periods. Requests only the bus can do
(torque, reboot) go to the bus thread's queue and finish there.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from concurrent.futures import Future
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot._description import RobotDescription
from robot.bus import (
    BusError,
    BusThread,
    CommunicationError,
    DynamixelBus,
)
from robot.control._high_level import BusRequest, ControlView, HighLevelController
from robot.control._joint_controller import (
    JointController,
    configure_servos,
    fault_flags,
    implausible_positions,
    position_ranges,
)
from robot.control._prediction import StancePredictor
from robot.control._primitives import ServoReading
from robot.control._settings import ControlSettings
from robot.control._snapshot import (
    build_state,
    servo_efficiencies,
    servo_power_figures,
    servo_torque_limits_nm,
    stopped,
)
from robot.control._state import FootholdPreview, RobotState
from robot.control._state_estimator import Estimate, StateEstimator
from robot.control._terrain import KnownSurface
from robot.control.commands import CommandResult, SetFoothold
from robot.kinematics import limb_forward

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

REQUEST_ATTEMPTS = 5
"""Tries of a reboot or torque request whose replies get lost on the bus."""

BUS_FAULT = "bus"
"""The fault entry that stands for the whole chain going silent (stale readings)."""

START_SETTLE_S = 0.5
"""The start-up pull tests wait this long [s] for the bus's readings to settle."""

MAX_SKIPPED_SNAPSHOTS = 10
"""Consecutive snapshots with positions beyond where the robot can be that are ignored."""

LOAD_WINDOW_S = 0.5
"""The checks see each joint's peak measured torque over this long [s] (torque off counts a
grip as unloaded only if it stayed so; shorter after start, the load is taken as unknown)."""


def wall_base_pose(description: RobotDescription, incline_deg: float = 60.0) -> FloatArray:
    """``T_world_base`` of the robot in its nominal stance on the wall through W's origin.

    The base sits over the origin with x up-slope and z along the wall's outward normal
    (architecture.md), as far out as the nominal stance puts the feet on the wall.
    """
    a = math.radians(incline_deg)
    x = np.array([0.0, math.cos(a), math.sin(a)])
    z = np.array([0.0, -math.sin(a), math.cos(a)])
    limb = description.limbs[0]
    standoff = -float(limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base[2])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = standoff * z
    return T


class RobotSystem:
    """The robot: bus thread, control loop, estimator and checks behind one thread-safe API.

    Parameters
    ----------
    description : the robot.
    port, baudrate : the chain's device (a U2D2's ``/dev/ttyUSB0`` or an emulator's pty).
    terrain : a scored terrain (``graspability.ScoredTerrain``, in W) for the foothold previews
        and the checks against the rock (footholds inside it or off the scan, base clearance).
    rate_hz : control and bus cycle rate [Hz].
    settings : controller tuning and safety margins.
    initial_T_world_base : where the robot is when it starts (4, 4); default
        :func:`wall_base_pose` for ``incline_deg``.
    incline_deg : the wall's incline [deg]; the wall passes through W's origin (its plane is
        the floor of every check against the rock).
    watchdog_s : the servos' Bus Watchdog [s]: they stop if the bus thread goes silent this
        long. Default the description's ``bus.watchdog_ms``.
    latency_timer_ms : the port's latency timer [ms], which sets the reply timeout. Default
        the description's ``bus.latency_timer_ms``.
    """

    def __init__(
        self,
        description: RobotDescription,
        port: str,
        baudrate: int,
        *,
        terrain: Any = None,
        rate_hz: float = 200.0,
        settings: ControlSettings | None = None,
        initial_T_world_base: ArrayLike | None = None,
        incline_deg: float = 60.0,
        watchdog_s: float | None = None,
        latency_timer_ms: float | None = None,
    ) -> None:
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"rate_hz must be in (0, 1000], got {rate_hz}")
        self.description = description
        self.port = port
        self.baudrate = baudrate
        self.rate_hz = rate_hz
        self.settings = settings or ControlSettings()
        self.terrain = terrain
        initial = (
            wall_base_pose(description, incline_deg)
            if initial_T_world_base is None
            else np.asarray(initial_T_world_base, dtype=float)
        )
        if initial.shape != (4, 4):
            raise ValueError(f"initial_T_world_base must be (4, 4), got {initial.shape}")
        self._initial_T = initial
        self.latency_timer_ms = (
            float(description.bus.latency_timer_ms) if latency_timer_ms is None
            else float(latency_timer_ms)
        )
        self.watchdog_s = (
            description.bus.watchdog_ms / 1000.0 if watchdog_s is None else float(watchdog_s)
        )
        self.predictor = StancePredictor(description, self.settings.gravity_world)
        self.surface = KnownSurface(
            incline_deg, terrain, palm_radius_m=description.gripper.grasp_search_radius_m
        )
        self._lookup = self.surface.lookup
        self.controller = HighLevelController(
            description, self.settings, self.predictor, self.surface
        )
        gripper_model = description.servo_model(description.gripper.model)
        self.estimator = StateEstimator(
            description, self.settings, self.predictor, initial,
            open_target_rad=self.controller.open_rad,
            grip_current_a=self.controller.grip_current_a,
            bite_current_a=self.settings.bite_current_fraction * gripper_model.stall_current_a,
        )
        self._estimate: Estimate | None = None
        self._torque_limits = servo_torque_limits_nm(description)
        self._standby_a, self._winding_ohm = servo_power_figures(description)
        self._efficiency = servo_efficiencies(description)
        self._ranges = position_ranges(description)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._wake = threading.Event()  # an accepted command, or stop: tick now
        self._thread: threading.Thread | None = None
        self._bus: DynamixelBus | None = None
        self._bus_thread: BusThread | None = None
        self._joints: JointController | None = None
        self._view: ControlView | None = None
        self._state: RobotState | None = None
        self._sequence = 0
        self._torque_enabled = True
        self._pending: list[tuple[BusRequest, Future[None]]] = []
        self._known_faults: dict[str, tuple[str, ...]] = {}
        self._loop_error: BaseException | None = None
        self._skipped = 0
        self._torque_history: deque[tuple[float, dict[str, float]]] = deque()

    # ---- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        """Connect, configure the servos, torque on holding the present pose, run the loops."""
        if self._thread is not None:
            return
        bus = DynamixelBus(
            self.port, self.baudrate, self.description.motor_specs(),
            latency_timer_ms=self.latency_timer_ms,
        )
        bus_thread = self._bring_up(bus)
        self._bus, self._bus_thread = bus, bus_thread
        self._joints = JointController(
            bus_thread, self.description.joint_limits(), self.settings.max_goal_step_rad,
            self._ranges,
        )
        try:
            self._torque_on_at_start()
        except BaseException:
            bus_thread.stop()
            bus.disconnect()
            self._bus = self._bus_thread = None
            raise
        self._joints.resync()
        self._tick(first=True)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()
        logger.info("robot system running at %.0f Hz on %s", self.rate_hz, self.port)

    def _torque_on_at_start(self, attempts: int = 5) -> None:
        """Torque on, holding the present pose; a chain that keeps losing replies fails the
        start (never run with the robot limp while believing it holds)."""
        assert self._joints is not None
        for attempt in range(attempts):
            try:
                self._joints.torque_on().result(timeout=5.0)
                return
            except CommunicationError as exc:
                if attempt == attempts - 1:
                    raise
                logger.warning("torque on at start, try %d: %s", attempt + 1, exc)
                time.sleep(0.1)
            except BusError as exc:  # a faulted servo refuses torque: the loop reports it
                logger.warning("torque on at start: %s", exc)
                return

    def _bring_up(self, bus: DynamixelBus, attempts: int = 3) -> BusThread:
        """Connect, configure the servos and start the bus thread, trying again after a pause
        when replies get lost (a chain just powered, or an emulator on a loaded host, may miss
        some); a servo that is really missing still fails, naming itself."""
        for attempt in range(attempts):
            try:
                bus.connect(retries=3)
                configure_servos(bus, self.description)
                bus_thread = BusThread(bus, self.rate_hz, watchdog_s=self.watchdog_s)
                bus_thread.start()
                return bus_thread
            except BusError as exc:  # lost replies, a missing answer, a failed first read
                bus.disconnect()
                if attempt == attempts - 1:
                    raise
                logger.warning("bring-up attempt %d failed (%s); trying again", attempt + 1, exc)
                time.sleep(0.2)
            except BaseException:
                bus.disconnect()
                raise
        raise AssertionError("unreachable")

    def stop(self) -> None:
        """Stop the control loop and the bus thread; torque stays as it is (the robot holds)."""
        if self._thread is not None:
            self._stop.set()
            self._wake.set()
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus_thread is not None:
            self._bus_thread.stop()
            self._bus_thread = None
        if self._bus is not None:
            self._bus.disconnect()
            self._bus = None
        with self._lock:
            if self._state is not None:
                self._state = stopped(self._state, self._state.sequence + 1)

    def __enter__(self) -> RobotSystem:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        """Whether the control loop runs."""
        return self._thread is not None and self._thread.is_alive()

    # ---- the public API ------------------------------------------------------------------
    def submit(self, command: object) -> CommandResult:
        """Check ``command`` now, on the latest estimate; start it if accepted.

        Thread-safe, never waits on hardware. Anything that is not a robot command, and any
        command while the system is not running, is refused with a code and a reason.
        """
        if not self.running:
            return CommandResult.refuse("not_running", "the robot system is not running")
        with self._lock:
            view = self._latest_view()
            result = self.controller.submit(command, view)  # type: ignore[arg-type]
        if result.accepted:
            self._wake.set()
        return result

    def preview_foothold(
        self, limb: str, point_world: ArrayLike, normal_world: ArrayLike
    ) -> FootholdPreview:
        """What :class:`SetFoothold` would do now, computed without moving anything.

        Raises ``ValueError`` naming the argument for an unknown limb or a malformed point or
        normal (nothing changes).
        """
        request = SetFoothold(limb, point_world, normal_world)  # type: ignore[arg-type]
        score, graspable = (None, None)
        if self._lookup is not None:
            score, graspable = self._lookup.at(request.point_world)
        with self._lock:
            view = self._latest_view()
            ready = self.controller.swing_readiness(limb, view)
            plan = self.controller.plan_swing(
                limb, np.array(request.point_world), np.array(request.normal_world), view
            )
        result = plan.result if not plan.result.accepted or ready.accepted else ready
        q_goal = None
        if plan.q_goal is not None:
            names = self.description.limb(limb).joint_names
            q_goal = dict(zip(names, plan.q_goal.tolist(), strict=True))
        return FootholdPreview(
            limb=limb,
            point_world=request.point_world,
            normal_world=request.normal_world,
            reachable=plan.reachable,
            feasible=result.accepted,
            code=result.code,
            reason=result.message,
            joint_positions_rad=q_goal,
            torque_margins_nm=plan.torque_margins_nm,
            stability_margin_m=plan.stability_margin_m,
            graspability=score,
            graspable=graspable,
        )

    def state(self) -> RobotState:
        """The latest snapshot (immutable). Raises ``RuntimeError`` before ``start()``."""
        with self._lock:
            if self._state is None:
                raise RuntimeError("no state yet: start() the robot system first")
            return self._state

    def wait_for(self, sequence: int, timeout_s: float = 1.0) -> RobotState:
        """Block until a snapshot newer than ``sequence`` is published (for scripts/tests)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            state = self.state()
            if state.sequence > sequence:
                return state
            time.sleep(0.5 / self.rate_hz)
        raise TimeoutError(f"no new state within {timeout_s} s")

    # ---- the loop ------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        min_gap = period / 4  # a flood of accepted commands must not run the loop flat out
        deadline = time.monotonic()
        while not self._stop.is_set():
            started = time.monotonic()
            try:
                self._tick()
            except Exception as exc:  # the loop must keep holding; report and go on
                logger.exception("control tick failed")
                self._loop_error = exc
                with self._lock:
                    self.controller.freeze(f"control error: {exc}", time.monotonic())
            deadline += period
            now = time.monotonic()
            if now > deadline:  # late: tick again now, and keep the phase unless a whole
                if now - deadline > period:  # period behind (then start the count afresh)
                    deadline = now
                continue
            if self._wake.wait(deadline - now):
                # a command came: tick now, and count the period from here on
                self._wake.clear()
                self._stop.wait(max(0.0, started + min_gap - time.monotonic()))
                deadline = time.monotonic()

    def _tick(self, *, first: bool = False) -> None:
        assert self._joints is not None
        states = self._joints.states()
        odd = implausible_positions(states.positions_rad, self._ranges)
        if odd and not first and self._skipped < MAX_SKIPPED_SNAPSHOTS:
            # a garbled reply; but a joint really past its limit (a limp limb that sagged)
            # must not freeze the loop: after a few skips the reading is believed
            self._skipped += 1
            logger.debug("skipping a snapshot with implausible positions of %s", odd)
            return
        self._skipped = 0
        now = time.monotonic()
        measured = {
            name: ServoReading(states.positions_rad[name], states.currents_a[name],
                               states.torques_nm.get(name, 0.0), states.timestamp_s)
            for name in states.positions_rad
        }
        faults = fault_flags(states)
        silent_s = now - states.timestamp_s
        if states.stale and silent_s > self.settings.stale_limit_s:
            faults[BUS_FAULT] = (f"no fresh servo readings for {silent_s:.1f} s",)
        with self._lock:
            self._finish_requests()
            if first:
                estimate = self.estimator.start(measured, now)
                if self.settings.pull_test_at_start:
                    self.controller.queue_pull_tests(
                        [limb for limb, g in estimate.grip.items() if g == "unverified"],
                        not_before_s=now + START_SETTLE_S,
                    )
            else:
                estimate = self.estimator.update(
                    measured, self.controller.intent, now_s=now,
                    pull_results=self.controller.pull_results,
                    busy=self.controller.busy_limbs,
                )
            self._estimate = estimate
            for event in estimate.events:
                self.controller.report(event)
            for slip in estimate.slips:  # a slip or a fall: freeze and hold, grips closed
                self.controller.freeze(slip, now)
            new = sorted(set(faults) - set(self._known_faults))
            if new:
                self.controller.freeze(
                    "servo fault on " + ", ".join(f"{n} ({', '.join(faults[n])})" for n in new)
                    + ": motion stopped",
                    now, keep_pull_tests=True,  # queued pull tests wait for the recovery
                )
            if BUS_FAULT in self._known_faults and BUS_FAULT not in faults and self.watchdog_s:
                # the chain answers again; servos that heard nothing meanwhile stopped
                self.controller.request(BusRequest("rearm"))
            self._known_faults = faults
            limp = [name for name in faults if name in measured]
            follow = limp + (list(measured) if not self._torque_enabled else [])
            self._view = ControlView(
                now, {n: r.position_rad for n, r in measured.items()},
                estimate.T_world_base, estimate.grip, faults, self._torque_enabled,
            )
            self._torque_history.append((now, dict(states.torques_nm)))
            while now - self._torque_history[0][0] > 2 * LOAD_WINDOW_S:
                self._torque_history.popleft()
            if not first:
                self.controller.after_estimate(self._view)  # e.g. start a queued pull test
            goals = self.controller.step(now, measured)
            self.controller.hold(measured, follow)  # a limp servo's goal follows it
            for name in follow:
                goals[name] = measured[name].position_rad
            self._start_requests()
            if not first:
                sendable = {n: q for n, q in goals.items() if n not in follow}
                self._joints.send(sendable)
            self._sequence += 1
            self._state = build_state(
                description=self.description, sequence=self._sequence, states=states,
                estimate=estimate, faults=faults, goals=self.controller.goals,
                torque_limits_nm=self._torque_limits, torque_enabled=self._torque_enabled,
                swing_limb=self.controller.swing_limb, primitive=self.controller.primitive,
                now_s=now, last_event=self.controller.last_event,
                standby_current_a=self._standby_a, winding_ohm=self._winding_ohm,
                efficiency=self._efficiency,
            )

    # ---- bus requests --------------------------------------------------------------------
    def _start_requests(self) -> None:
        assert self._joints is not None
        for request in self.controller.take_bus_requests():
            if request.kind == "reboot":
                assert request.servo is not None
                future = self._joints.reboot(request.servo)
            elif request.kind == "torque_off":
                future = self._joints.torque_off()
                self._torque_enabled = False
            elif request.kind == "rearm":
                future = self._joints.rearm_watchdog(self.watchdog_s)
            else:
                future = self._joints.torque_on()
            self._pending.append((request, future))

    def _finish_requests(self) -> None:
        assert self._joints is not None
        still: list[tuple[BusRequest, Future[None]]] = []
        for request, future in self._pending:
            if not future.done():
                still.append((request, future))
                continue
            error = future.exception()
            target = request.servo or "every servo"
            # a lost reply, a garbled one (a late reply taken for the next: ValueError), a
            # write that did not take: every request is idempotent, so try again
            retry = isinstance(error, BusError | ValueError)
            if retry and request.attempt < REQUEST_ATTEMPTS:
                logger.info("%s of %s lost a reply (%s); trying again", request.kind, target, error)
                self.controller.request(
                    BusRequest(request.kind, request.servo, request.attempt + 1)
                )
                continue
            if error is not None:
                self.controller.report(f"{request.kind} of {target} failed: {error}")
                logger.warning("%s of %s failed: %s", request.kind, target, error)
                if request.kind == "torque_on":
                    self._torque_enabled = False
                continue
            if request.kind == "torque_on":
                self._torque_enabled = True
            self._joints.resync([request.servo] if request.servo else None)
            if request.kind == "rearm":  # housekeeping: the operator's last event stays
                logger.info("servo watchdogs re-armed, goals resent")
                continue
            self.controller.report(f"{request.kind} of {target} done")
            logger.info("%s of %s done", request.kind, target)
            if request.kind == "reboot" and self.watchdog_s:
                # the bus thread stood still while the servo booted: the others heard nothing
                # and their watchdogs may have tripped
                self.controller.request(BusRequest("rearm"))
        self._pending = still

    # ---- snapshots -----------------------------------------------------------------------
    def _latest_view(self) -> ControlView:
        if self._view is None:
            raise RuntimeError("no estimate yet")
        view = self._view
        now = time.monotonic()
        return ControlView(
            now, view.positions_rad, view.T_world_base, view.grip, view.faults,
            view.torque_enabled, self._peak_torques(now),
        )

    def _peak_torques(self, now: float) -> dict[str, float]:
        """Each joint's measured torque [N·m] of largest magnitude over the last
        :data:`LOAD_WINDOW_S`; empty (unknown) until the loop has run that long."""
        history = self._torque_history
        if not history or now - history[0][0] < LOAD_WINDOW_S:
            return {}
        peak: dict[str, float] = {}
        for when, torques in history:
            if now - when > LOAD_WINDOW_S:
                continue
            for name, tau in torques.items():
                if abs(tau) >= abs(peak.get(name, 0.0)):
                    peak[name] = tau
        return peak
