"""``RobotSystem``: the facade the server uses. It owns the bus thread and the control loop.

The control loop reads the bus thread's latest servo snapshot, updates the state estimate
(base pose, grip states, faults), runs the high-level controller one tick and hands the goals to
the joint controller; then it publishes an immutable :class:`RobotState`. ``submit`` checks a
command synchronously against the latest estimate under the same lock and returns at once; it
never waits on the bus. Requests only the bus can do (torque, reboot) go to the bus thread's
queue and finish there.
"""

from __future__ import annotations

import logging
import math
import threading
import time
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
    JointStates,
    ModelMismatchError,
)
from robot.control import safety
from robot.control._estimator import (
    HOLDING_STATES,
    BasePoseEstimator,
    GripState,
    classify_grip,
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
from robot.control._state import (
    FootholdPreview,
    JointTelemetry,
    LimbTelemetry,
    PrimitiveStatus,
    RobotState,
    frozen_array,
)
from robot.control._terrain import GraspabilityLookup
from robot.control.commands import LIMB_NAMES, CommandResult, SetFoothold
from robot.kinematics import limb_forward

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

REQUEST_ATTEMPTS = 3
"""Tries of a reboot or torque request whose replies get lost on the bus."""

MAX_SKIPPED_SNAPSHOTS = 10
"""Consecutive snapshots with positions beyond where the robot can be that are ignored."""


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
    terrain : a scored terrain (``graspability.ScoredTerrain``) for the foothold previews.
    rate_hz : control and bus cycle rate [Hz].
    settings : controller tuning and safety margins.
    initial_T_world_base : where the robot is when it starts (4, 4); default
        :func:`wall_base_pose` for ``incline_deg``.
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
        self._lookup = (
            GraspabilityLookup(terrain, description.gripper.grasp_search_radius_m)
            if terrain is not None
            else None
        )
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
        self.controller = HighLevelController(description, self.settings, self.predictor)
        self.estimator = BasePoseEstimator(initial, self.settings.slip_threshold_m)
        self._torque_limits = self._servo_torque_limits()
        self._ranges = position_ranges(description)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._bus: DynamixelBus | None = None
        self._bus_thread: BusThread | None = None
        self._joints: JointController | None = None
        self._view: ControlView | None = None
        self._state: RobotState | None = None
        self._sequence = 0
        self._grip: dict[str, GripState] = {}
        self._torque_enabled = True
        self._pending: list[tuple[BusRequest, Future[None]]] = []
        self._known_faults: dict[str, tuple[str, ...]] = {}
        self._stability_m = math.nan
        self._drift: dict[str, float] = {}
        self._feet_world: dict[str, FloatArray] = {}
        self._loop_error: BaseException | None = None
        self._skipped = 0
        self._bitten: dict[str, bool] = dict.fromkeys(LIMB_NAMES, True)
        gripper_model = description.servo_model(description.gripper.model)
        self._bite_current_a = self.settings.bite_current_fraction * gripper_model.stall_current_a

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
        for attempt in range(REQUEST_ATTEMPTS):
            try:
                self._joints.torque_on().result(timeout=5.0)
                break
            except CommunicationError as exc:
                logger.warning("torque on at start, try %d: %s", attempt + 1, exc)
            except BusError as exc:  # a faulted servo refuses torque: the loop reports it
                logger.warning("torque on at start: %s", exc)
                break
        self._joints.resync()
        self._tick(first=True)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()
        logger.info("robot system running at %.0f Hz on %s", self.rate_hz, self.port)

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
            except (CommunicationError, ModelMismatchError) as exc:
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
                self._publish(self._state_to_publish(running=False))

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
            return self.controller.submit(command, view)  # type: ignore[arg-type]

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
            ready = safety.first_refusal(
                self.controller._can_move(view),
                self.controller._free_limb(limb, view, "swing it"),
                self.controller._idle(),
            )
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
        deadline = time.monotonic()
        while not self._stop.is_set():
            try:
                self._tick()
            except Exception as exc:  # the loop must keep holding; report and go on
                logger.exception("control tick failed")
                self._loop_error = exc
                with self._lock:
                    self.controller.freeze(f"control error: {exc}")
            deadline += period
            now = time.monotonic()
            if now > deadline:
                deadline = now
                continue
            self._stop.wait(deadline - now)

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
            name: ServoReading(states.positions_rad[name], states.currents_a[name])
            for name in states.positions_rad
        }
        faults = fault_flags(states)
        with self._lock:
            self._finish_requests()
            self._estimate(measured, first=first)
            new = sorted(set(faults) - set(self._known_faults))
            if new:
                self.controller.freeze(
                    "servo fault on " + ", ".join(f"{n} ({', '.join(faults[n])})" for n in new)
                    + ": motion stopped"
                )
            self._known_faults = faults
            follow = list(faults) + (list(measured) if not self._torque_enabled else [])
            goals = self.controller.step(now, measured)
            self.controller.hold(measured, follow)  # a limp servo's goal follows it
            for name in follow:
                goals[name] = measured[name].position_rad
            self._view = ControlView(
                now, {n: r.position_rad for n, r in measured.items()},
                self.estimator.T_world_base, dict(self._grip), faults, self._torque_enabled,
            )
            self._start_requests()
            if not first:
                sendable = {n: q for n, q in goals.items() if n not in follow}
                self._joints.send(sendable)
            self._publish(self._state_to_publish(states=states, now=now, running=True))

    def _estimate(self, measured: dict[str, ServoReading], *, first: bool) -> None:
        feet_base = {
            limb: limb_forward(
                self.description.limb(limb),
                [measured[j].position_rad for j in self.description.limb(limb).joint_names],
            ).foot_in_base
            for limb in LIMB_NAMES
        }
        gripper = self.description.gripper
        closed = gripper.closed_horn_rad / gripper.worm_reduction * gripper.sign
        opened = gripper.open_horn_rad / gripper.worm_reduction * gripper.sign
        open_target = self.controller._open_rad
        if first:
            self._grip = {}
            for limb in LIMB_NAMES:
                reading = measured[f"{limb}_gripper"]
                self._grip[limb] = classify_grip(
                    "open", None, reading.position_rad, reading.current_a,
                    open_rad=opened, closed_rad=closed,
                    tolerance_rad=self.settings.gripper_tolerance_rad,
                    grip_current_a=self.controller.grip_current_a, drifting=False,
                )
            holding = {limb: feet_base[limb] for limb in LIMB_NAMES
                       if self._grip[limb] in HOLDING_STATES}
            self.estimator.reset(self._initial_T, holding)
        estimate = self.estimator.update(feet_base)
        self._drift = estimate.drift_m
        self._feet_world = estimate.feet_world
        for limb in LIMB_NAMES:
            reading = measured[f"{limb}_gripper"]
            previous = self._grip[limb]
            intent = self.controller.intent[limb]
            if intent != "close" or previous == "open":
                self._bitten[limb] = intent is None  # start-up grips are taken as holding
            if abs(reading.current_a) >= self._bite_current_a:
                self._bitten[limb] = True
            state = classify_grip(
                previous, intent, reading.position_rad, reading.current_a,
                open_rad=open_target, closed_rad=closed,
                tolerance_rad=self.settings.gripper_tolerance_rad,
                grip_current_a=self.controller.grip_current_a,
                drifting=estimate.drift_m.get(limb, 0.0) > self.settings.slip_threshold_m,
                bitten=self._bitten[limb],
            )
            if state == "gripped" and limb not in self.estimator.anchors:
                self.estimator.anchor(limb, feet_base[limb])
            elif state not in HOLDING_STATES and previous in HOLDING_STATES:
                self.estimator.forget(limb)
            if state == "slipping" and previous != "slipping":
                if self._bitten[limb]:
                    logger.warning("%s is slipping (%.1f mm)", limb,
                                   1000 * estimate.drift_m.get(limb, 0.0))
                else:
                    self.controller.last_event = f"{limb} closed on nothing: no grip"
                    logger.warning(self.controller.last_event)
            self._grip[limb] = state
        q_by_limb = {
            limb: np.array([measured[j].position_rad
                            for j in self.description.limb(limb).joint_names])
            for limb in LIMB_NAMES
        }
        gripping = [limb for limb in LIMB_NAMES if self._grip[limb] == "gripped"]
        self._stability_m = self.predictor.margin_m(
            self.estimator.T_world_base, q_by_limb, gripping
        )

    # ---- bus requests --------------------------------------------------------------------
    def _start_requests(self) -> None:
        assert self._joints is not None
        while self.controller.bus_requests:
            request = self.controller.bus_requests.pop(0)
            if request.kind == "reboot":
                assert request.servo is not None
                future = self._joints.reboot(request.servo)
            elif request.kind == "torque_off":
                future = self._joints.torque_off()
                self._torque_enabled = False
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
            if isinstance(error, CommunicationError) and request.attempt < REQUEST_ATTEMPTS:
                logger.info("%s of %s lost a reply (%s); trying again", request.kind, target, error)
                self.controller.bus_requests.append(
                    BusRequest(request.kind, request.servo, request.attempt + 1)
                )
                continue
            if error is not None:
                self.controller.last_event = f"{request.kind} of {target} failed: {error}"
                logger.warning(self.controller.last_event)
                if request.kind == "torque_on":
                    self._torque_enabled = False
                continue
            if request.kind == "torque_on":
                self._torque_enabled = True
            self._joints.resync([request.servo] if request.servo else None)
            self.controller.last_event = f"{request.kind} of {target} done"
            logger.info(self.controller.last_event)
        self._pending = still

    # ---- snapshots -----------------------------------------------------------------------
    def _latest_view(self) -> ControlView:
        if self._view is None:
            raise RuntimeError("no estimate yet")
        view = self._view
        return ControlView(
            time.monotonic(), view.positions_rad, view.T_world_base, view.grip, view.faults,
            view.torque_enabled,
        )

    def _servo_torque_limits(self) -> dict[str, float]:
        limits = {name: self.description.stall_torque_joint_nm(name)
                  for name in self.description.joint_names}
        gripper = self.description.gripper
        stall = self.description.servo_model(gripper.model).stall_torque_nm
        for limb in self.description.limbs:
            limits[limb.gripper_name] = stall * gripper.worm_reduction * gripper.worm_efficiency
        return limits

    def _state_to_publish(
        self, *, states: JointStates | None = None, now: float | None = None, running: bool
    ) -> RobotState:
        if states is None:
            assert self._state is not None
            old = self._state
            return RobotState(
                old.sequence + 1, time.time(), old.joints, old.total_power_w, old.faults,
                old.T_world_base, old.limbs, old.stability_margin_m, old.swing_limb,
                None, old.torque_enabled, running, old.bus_age_s, old.last_event, old.gripping,
            )
        faults = self._known_faults
        goals = self.controller.goals
        joints: dict[str, JointTelemetry] = {}
        total_power = 0.0
        for name in states.positions_rad:
            current = states.currents_a[name]
            power = abs(states.voltages_v.get(name, 12.0) * current)
            total_power += power
            torque = states.torques_nm[name]
            limit = self._torque_limits[name]
            joints[name] = JointTelemetry(
                name=name,
                position_rad=states.positions_rad[name],
                velocity_rad_s=states.velocities_rad_s[name],
                current_a=current,
                torque_nm=torque,
                torque_limit_nm=limit,
                torque_margin_nm=limit - abs(torque),
                temperature_c=states.temperatures_c[name],
                power_w=power,
                goal_rad=goals.get(name, states.positions_rad[name]),
                torque_enabled=self._torque_enabled and name not in faults,
                fault=faults.get(name, ()),
            )
        gripper = self.description.gripper
        limbs = {}
        for limb in LIMB_NAMES:
            grip = self._grip[limb]
            horn = states.positions_rad[f"{limb}_gripper"] * gripper.worm_reduction * gripper.sign
            foot = self._feet_world[limb]
            limbs[limb] = LimbTelemetry(
                limb=limb,
                contact=grip in HOLDING_STATES and limb in self.estimator.anchors,
                grip=grip,
                foot_world=(float(foot[0]), float(foot[1]), float(foot[2])),
                gripper_closure=gripper.closure_fraction(horn),
                drift_m=self._drift.get(limb, 0.0),
            )
        primitive = self.controller.primitive
        status = None
        if primitive is not None and now is not None:
            status = PrimitiveStatus(
                primitive.name, primitive.limb, primitive.phase, primitive.progress(now)
            )
        return RobotState(
            sequence=self._sequence + 1,
            timestamp_s=time.time(),
            joints=joints,
            total_power_w=total_power,
            faults=dict(faults),
            T_world_base=frozen_array(self.estimator.T_world_base),
            limbs=limbs,
            stability_margin_m=self._stability_m,
            swing_limb=self.controller.swing_limb,
            primitive=status,
            torque_enabled=self._torque_enabled,
            running=running,
            bus_age_s=(time.monotonic() - states.timestamp_s),
            last_event=self.controller.last_event,
            gripping=tuple(limb for limb in LIMB_NAMES if self._grip[limb] == "gripped"),
        )

    def _publish(self, state: RobotState) -> None:
        self._sequence = state.sequence
        self._state = state

