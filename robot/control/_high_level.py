"""The high-level controller: checks each step command and turns it into a motion primitive.

It sees the robot through a :class:`ControlView` (the latest estimate), checks a command with
the safety rules on it, and if accepted installs a primitive: a swing (lift, transfer, descend,
align), a jog, a grip, a release or a base move. Every tick :meth:`HighLevelController.step`
runs the primitives and returns the goal of every servo. Requests that need the bus itself
(torque, reboot) are queued for the bus's thread; the owner of the bus takes them with
:meth:`HighLevelController.take_bus_requests` and hands news back with
:meth:`~HighLevelController.report` and :meth:`~HighLevelController.request`, never by writing
the controller's fields.
Nothing here waits on hardware, so checks are synchronous and cheap.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control import safety
from robot.control._estimator import HOLDING_STATES, GripIntent, GripState
from robot.control._grip_belief import COUNTED_STATES
from robot.control._low_level import LowLevelController
from robot.control._prediction import StancePredictor
from robot.control._primitives import (
    GripperPrimitive,
    JogPrimitive,
    JointPathPrimitive,
    Primitive,
    ServoReading,
)
from robot.control._pull_test import PullOutcome, PullTestPrimitive
from robot.control._sag import Offset, free_limb_sag_offset
from robot.control._settings import ControlSettings
from robot.control._support import stance_support_margin_m
from robot.control._task_space import translated, vector_world_to_base
from robot.control._terrain import KnownSurface
from robot.control._trajectory import JointPath
from robot.control.commands import (
    LIMB_NAMES,
    Command,
    CommandResult,
    Grip,
    JogLimb,
    MoveBase,
    PullTest,
    RebootJoint,
    Release,
    SelectSwingLimb,
    SetFoothold,
    Stop,
    TorqueOff,
    TorqueOn,
)
from robot.errors import UnreachableError
from robot.kinematics import (
    foot_torques_for_chain,
    gravity_torques_for_chain,
    limb_chain,
    limb_forward,
)

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Unload:
    """A limb's goals moving from ``held`` [rad] to the angles it stands at plus ``offset`` of
    them (what carries its own weight) over ``duration_s`` from ``start_s`` (smoothstep: no
    jump in velocity at either end), before its gripper opens. The target follows the measured
    angles: as the other grips take the load the base settles and the held foot turns the
    limb's joints, which a target fixed at the start would then press against."""

    joints: tuple[str, ...]
    held: FloatArray
    offset: Offset
    start_s: float
    duration_s: float

    def goals(self, now_s: float, q_now: FloatArray) -> dict[str, float]:
        """The goals at ``now_s`` by joint, for the limb's measured angles ``q_now`` (4,)."""
        s = min(max((now_s - self.start_s) / self.duration_s, 0.0), 1.0)
        blend = s * s * (3.0 - 2.0 * s)
        relaxed = q_now + self.offset(q_now)
        q = self.held + blend * (relaxed - self.held)
        return dict(zip(self.joints, q.tolist(), strict=True))

    def done(self, now_s: float) -> bool:
        """True once the goals are the relaxed ones."""
        return now_s >= self.start_s + self.duration_s


OK = CommandResult.ok()


def _limb_of(servo: str) -> str | None:
    """The limb of a servo name, None for faults that are not a limb's (the silent bus)."""
    try:
        return safety.limb_of(servo)
    except ValueError:
        return None


@dataclass(frozen=True)
class ControlView:
    """What the checks look at: the latest estimate of the robot.

    ``positions_rad`` holds every servo (joints and grippers) by name; ``grip`` each limb's
    grip state; ``faults`` the servos with latched hardware errors and their flags.
    """

    now_s: float
    positions_rad: Mapping[str, float]
    T_world_base: FloatArray
    grip: Mapping[str, GripState]
    faults: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    torque_enabled: bool = True
    torques_nm: Mapping[str, float] = field(default_factory=dict)
    """Measured joint torques [N·m] (from the servo currents); empty when not known."""

    def limb_q(self, description: RobotDescription, limb: str) -> FloatArray:
        """Joint angles (4,) [rad] of one limb."""
        return np.array([self.positions_rad[j] for j in description.limb(limb).joint_names])

    def q_by_limb(self, description: RobotDescription) -> dict[str, FloatArray]:
        """Joint angles (4,) [rad] of every limb."""
        return {limb: self.limb_q(description, limb) for limb in LIMB_NAMES}

    @property
    def gripping(self) -> tuple[str, ...]:
        """Limbs whose grips are verified by a pull test: the only ones counted on."""
        return tuple(limb for limb in LIMB_NAMES if self.grip.get(limb) in COUNTED_STATES)

    @property
    def closed(self) -> tuple[str, ...]:
        """Limbs whose grippers are closed and bit (verified or not yet)."""
        return tuple(limb for limb in LIMB_NAMES if self.grip.get(limb) in HOLDING_STATES)


SERVO_P_GAIN = 800
"""Position P Gain the servos run with (the X series' factory value)."""


def joint_compliance_rad_per_nm(description: RobotDescription) -> dict[str, float]:
    """How far [rad] each joint stands off its goal per N·m of load: a position-mode servo's P
    controller gives full PWM (the stall torque) at ``885 / (P / 128)`` ticks of error; through
    a reducer of ratio ``r`` the joint is ``r^2 eta`` times stiffer than the horn."""
    compliance = {}
    for name in description.joint_names:
        joint = description.joint(name)
        stall = description.servo_model(joint.model).stall_torque_nm
        horn_nm_per_rad = stall * (SERVO_P_GAIN / 128.0) / 885.0 * 4096.0 / (2.0 * math.pi)
        compliance[name] = 1.0 / (horn_nm_per_rad * joint.reduction**2 * joint.efficiency)
    return compliance


@dataclass(frozen=True)
class BusRequest:
    """Something only the bus's thread may do: ``kind`` on ``servo`` (None = all servos).

    ``attempt`` counts the tries: a request lost to a communication error is tried again.
    """

    kind: Literal["torque_off", "torque_on", "reboot", "rearm"]
    servo: str | None = None
    attempt: int = 1


@dataclass(frozen=True)
class SwingPlan:
    """A checked swing: the result, the joint goal, the timed phases and the predictions."""

    result: CommandResult
    reachable: bool
    q_goal: FloatArray | None = None
    segments: tuple[tuple[str, JointPath], ...] = ()
    torque_margins_nm: dict[str, float] = field(default_factory=dict)
    stability_margin_m: float | None = None


class HighLevelController:
    """Step commands → checked primitives → servo goals (see the module docstring)."""

    def __init__(
        self,
        description: RobotDescription,
        settings: ControlSettings,
        predictor: StancePredictor | None = None,
        surface: KnownSurface | None = None,
    ) -> None:
        self.description = description
        self.settings = settings
        self.surface = surface or KnownSurface(
            60.0, palm_radius_m=description.gripper.grasp_search_radius_m
        )
        """The rock as the robot knows it (wall plane and scored map): footholds and base
        moves are checked against it."""
        self.limits = settings.safety
        self.predictor = predictor or StancePredictor(description, settings.gravity_world)
        self.low_level = LowLevelController(description, settings)
        self.limbs = self.low_level.limbs
        self.swing_limb: str | None = None
        self.intent: dict[str, GripIntent] = dict.fromkeys(LIMB_NAMES)
        self.motion: Primitive | None = None
        self.grippers: dict[str, GripperPrimitive] = {}
        self.goals: dict[str, float] = {}
        self.unloading: dict[str, Unload] = {}
        """Limbs handing their load to the others before their gripper opens."""
        self._to_relax: set[str] = set()
        """Limbs whose gripper has just opened: relaxed at the next estimate."""
        self.bus_requests: list[BusRequest] = []
        self.last_event = ""
        self.compliance_rad_per_nm = joint_compliance_rad_per_nm(description)
        self.pull_queue: list[str] = []
        self.pull_results: dict[str, PullOutcome] = {}
        self._pull_serial = 0
        self._pull_not_before_s = -math.inf
        gripper = description.gripper
        self._closed_rad = gripper.closed_joint_rad
        self.open_rad = (
            gripper.horn_for_closure(settings.release_closure) / gripper.worm_reduction
        ) * gripper.sign
        model = description.servo_model(gripper.model)
        self.gripper_speed_rad_s = (
            settings.gripper_speed_fraction
            * model.no_load_speed_rpm * 2 * math.pi / 60 / gripper.worm_reduction
        )
        self.grip_current_a = settings.grip_current_fraction * model.stall_current_a

    # ---- the per-tick loop ---------------------------------------------------------------
    def step(self, now_s: float, measured: Mapping[str, ServoReading]) -> dict[str, float]:
        """Run the primitives one tick; the goal [rad] of every servo (held ones unchanged)."""
        if not self.goals:
            self.goals = {name: reading.position_rad for name, reading in measured.items()}
        if self.motion is not None:
            self.goals.update(self.motion.step(now_s, measured))
            if self.motion.finished:
                if self.motion.failure:
                    self.last_event = f"{self.motion.name} failed: {self.motion.failure}"
                if isinstance(self.motion, PullTestPrimitive):
                    self._pull_finished(self.motion)
                self.motion = None
        for limb, unload in list(self.unloading.items()):
            if all(name in measured for name in unload.joints):
                q_now = np.array([measured[name].position_rad for name in unload.joints])
                self.goals.update(unload.goals(now_s, q_now))
            if unload.done(now_s) or limb not in self.grippers:
                del self.unloading[limb]
        for limb, primitive in list(self.grippers.items()):
            self.goals.update(primitive.step(now_s, measured))
            if primitive.name == "release" and primitive.phase != "unloading":
                self.intent[limb] = "open"  # from now on the gripper opens
            if primitive.finished:
                if primitive.failure:
                    self.last_event = f"{primitive.name} {limb} failed: {primitive.failure}"
                elif primitive.name == "grip" and self.settings.pull_test_after_grip:
                    self.queue_pull_tests([limb])
                elif primitive.name == "release":
                    self._to_relax.add(limb)
                del self.grippers[limb]
        return dict(self.goals)

    def _relax_released(self, view: ControlView) -> None:
        """A limb whose gripper has opened holds itself where it is: its goals become its
        measured angles plus the offset that carries its own weight (``_sag``). The unload
        before the opening used the angles of the loaded stance; as the others took the load,
        the base settled and left the limb pressing on the rock by what it moved."""
        for limb in sorted(self._to_relax):
            if view.grip.get(limb) == "opening":
                continue  # the belief follows the gripper's readings a tick later
            self._to_relax.discard(limb)
            if view.grip.get(limb) != "open" or limb in self.grippers or (
                    self.motion is not None and self.motion.limb == limb):
                continue  # gripping again, or already moving: its goals are someone's
            names = self.description.limb(limb).joint_names
            q = view.limb_q(self.description, limb)
            relaxed = q + self._sag_offset(limb, view)(q)
            self.goals.update(zip(names, relaxed.tolist(), strict=True))

    # ---- pull tests ------------------------------------------------------------------------
    def queue_pull_tests(self, limbs: list[str], *, not_before_s: float | None = None) -> None:
        """Pull-test these limbs by themselves, one at a time, as soon as nothing else moves
        (and not before ``not_before_s`` [s]: the start lets the readings settle first)."""
        if not_before_s is not None:
            self._pull_not_before_s = not_before_s
        for limb in limbs:
            if limb not in self.pull_queue:
                self.pull_queue.append(limb)

    @property
    def busy_limbs(self) -> tuple[str, ...]:
        """Limbs whose loads change on purpose now: the limb of a pull test or a swing, and
        every limb while the base moves or a gripper opens or closes (the compliant stance
        shares the load anew: a limb's joints may lose two thirds of it without a slip)."""
        if self.grippers or (self.motion is not None and self.motion.limb is None):
            return LIMB_NAMES
        if self.motion is not None and self.motion.limb is not None:
            return (self.motion.limb,)
        return ()

    def after_estimate(self, view: ControlView) -> None:
        """Relax a limb that has just opened; start the next queued pull test once nothing
        moves and its grip waits for one."""
        self._relax_released(view)
        if not self.pull_queue or self.motion is not None or view.now_s < self._pull_not_before_s:
            return
        limb = self.pull_queue[0]
        if limb in self.grippers or view.grip.get(limb) == "closing":
            return  # still closing, or closed and not yet judged from its readings
        if view.grip.get(limb) != "unverified":
            self.pull_queue.pop(0)  # opened, closed on nothing, or verified meanwhile
            return
        result = self._pull_ready(limb, view)
        if result.code in ("fault", "torque_off", "busy"):
            return  # wait until the robot is healthy and idle again
        self.pull_queue.pop(0)
        if not result.accepted:
            self.last_event = f"{limb}'s pull test cannot run: {result.message}"
            logger.warning(self.last_event)
            return
        self._start_pull_test(limb, view)

    def _pull_ready(self, limb: str, view: ControlView) -> CommandResult:
        if not view.torque_enabled:
            return CommandResult.refuse("torque_off", "torque is off; turn it on first")
        faults = safety.check_no_faults(view.faults)
        if not faults.accepted:
            return faults
        if view.grip.get(limb) not in HOLDING_STATES:
            return CommandResult.refuse(
                "limb_not_gripping",
                f"{limb} is {view.grip.get(limb, 'open')}: only a closed grip that bit can be "
                "pull-tested",
            )
        others = [name for name in view.closed if name != limb]
        if len(others) < 2:
            return CommandResult.refuse(
                "too_few_grips",
                f"a pull test of {limb} needs two other closed grips to pull against "
                f"({', '.join(others) or 'none'} closed)",
            )
        if limb in self.grippers:
            return CommandResult.refuse("busy", f"{limb}'s gripper is still moving")
        return self._idle()

    def _pull_test(self, command: PullTest, view: ControlView) -> CommandResult:
        result = self._pull_ready(command.limb, view)
        if not result.accepted:
            return result
        self._start_pull_test(command.limb, view)
        return CommandResult.ok(
            f"pull test of {command.limb}: loading it to "
            f"{self.settings.pull_test.target_force_n:.0f} N in "
            f"{self.settings.pull_test.steps} steps"
        )

    def _start_pull_test(self, limb: str, view: ControlView) -> None:
        controller = self.limbs[limb]
        spec = self.description.limb(limb)
        chain = limb_chain(spec, view.limb_q(self.description, limb))
        reference = [name for name in view.closed if name != limb]
        description = self.description

        def feet_base(measured: Mapping[str, ServoReading]) -> dict[str, FloatArray]:
            feet = {}
            for name in [limb, *reference]:
                limb_spec = description.limb(name)
                q = np.array([measured[j].position_rad for j in limb_spec.joint_names])
                feet[name] = limb_forward(limb_spec, q).foot_in_base
            return feet

        def push_map(q: FloatArray) -> FloatArray:
            c = limb_chain(spec, q)
            return np.column_stack(
                [foot_torques_for_chain(c, e, np.zeros(3)) for e in np.eye(3)]
            )

        gravity_base = view.T_world_base[:3, :3].T @ np.asarray(self.settings.gravity_world)

        def own_weight(q: FloatArray) -> FloatArray:
            return np.asarray(gravity_torques_for_chain(spec, limb_chain(spec, q), gravity_base))

        self.motion = PullTestPrimitive(
            limb, controller.joint_names, solve=controller.solve, feet_base=feet_base,
            push_map=push_map, own_weight=own_weight, reference=reference,
            foot_base=chain.foot_in_base,
            normal_base=chain.palm_normal_in_base, start_s=view.now_s,
            settings=self.settings.pull_test,
            goal_start=np.array([self.goals[j] for j in controller.joint_names])
            if all(j in self.goals for j in controller.joint_names) else None,
        )
        logger.info("pull test of %s started", limb)

    def _pull_finished(self, test: PullTestPrimitive) -> None:
        assert test.limb is not None
        if test.result is None:
            self.last_event = f"pull test of {test.limb} stopped before a verdict: {test.detail}"
            return
        passed, reason = test.result
        self._pull_serial += 1
        self.pull_results[test.limb] = PullOutcome(self._pull_serial, passed, reason)
        if passed:  # news only when it went wrong; the limb's telemetry says it passed
            logger.info("%s pull test passed: %s", test.limb, reason)
        else:
            self.last_event = f"{test.limb} pull test failed: no hold ({reason})"

    # ---- what the owner of the bus hands in and takes out -------------------------------
    def request(self, request: BusRequest) -> None:
        """Queue a request only the bus's thread may run (the owner's own, e.g. a re-arm)."""
        self.bus_requests.append(request)

    def take_bus_requests(self) -> list[BusRequest]:
        """The queued bus requests, oldest first; the queue is empty afterwards."""
        taken, self.bus_requests = self.bus_requests, []
        return taken

    def report(self, event: str) -> None:
        """Make ``event`` (words an operator reads: a slip, a finished reboot) the last event."""
        self.last_event = event

    def hold(self, measured: Mapping[str, ServoReading], servos: list[str] | None = None) -> None:
        """Make the present positions of ``servos`` (default all) their goals."""
        for name in servos if servos is not None else list(measured):
            if name in measured:
                self.goals[name] = measured[name].position_rad

    def freeze(self, reason: str, now_s: float | None = None, *,
               keep_pull_tests: bool = False) -> None:
        """Stop all motion where it is and keep the grips: closing grippers finish closing, and
        a gripper still opening closes again (from ``now_s`` [s]; without a time it stops)."""
        if not keep_pull_tests:  # an operator's stop or a slip: nothing starts by itself
            self.pull_queue.clear()
        if isinstance(self.motion, PullTestPrimitive) and now_s is not None:
            logger.info("stopping the pull test of %s: %s", self.motion.limb, reason)
            self.motion.abort(reason, now_s)  # it unloads the foot, then ends
            if keep_pull_tests and self.motion.limb is not None:
                self.pull_queue.insert(0, self.motion.limb)  # again once recovered
        elif self.motion is not None:
            logger.info("stopping %s: %s", self.motion.name, reason)
            self.motion = None
        self.unloading.clear()  # a limb handing over its load stops where it is
        for limb, primitive in list(self.grippers.items()):
            if primitive.name == "release" and primitive.phase == "unloading":
                del self.grippers[limb]  # the gripper never moved: it holds as it did
                logger.info("%s: release stopped before its gripper opened", limb)
            elif primitive.name == "release":
                del self.grippers[limb]
                if now_s is not None:
                    self._start_grip(limb, now_s)
                    logger.info("%s: release stopped, closing again", limb)
        self.last_event = reason

    @property
    def primitive(self) -> Primitive | None:
        """The primitive to report: the motion, else a gripper operation."""
        if self.motion is not None:
            return self.motion
        return next(iter(self.grippers.values()), None)

    # ---- commands -------------------------------------------------------------------------
    def submit(self, command: Command, view: ControlView) -> CommandResult:
        """Check ``command`` against ``view`` and, if accepted, start it."""
        handlers = {
            SelectSwingLimb: self._select,
            SetFoothold: self._set_foothold,
            JogLimb: self._jog,
            MoveBase: self._move_base,
            Grip: self._grip,
            Release: self._release,
            Stop: self._stop,
            TorqueOff: self._torque_off,
            TorqueOn: self._torque_on,
            RebootJoint: self._reboot,
            PullTest: self._pull_test,
        }
        handler = handlers.get(type(command))
        if handler is None:
            return CommandResult.refuse("bad_command", f"not a robot command: {command!r}")
        result: CommandResult = handler(command, view)  # type: ignore[operator]
        if result.accepted:
            logger.info("accepted %s: %s", command, result.message)
        else:
            logger.info("refused %s: %s %s", command, result.code, result.message)
        return result

    def _can_move(self, view: ControlView, limb: str | None = None) -> CommandResult:
        """Torque on and no fault; a free ``limb`` may also move while servos of *other* limbs
        are faulted, as long as the healthy grips carry the robot (the way back to four grips:
        swing the free limb to a foothold and grip it)."""
        if not view.torque_enabled:
            return CommandResult.refuse("torque_off", "torque is off; turn it on before moving")
        if limb is None:
            return safety.check_no_faults(view.faults)
        elsewhere = {j: f for j, f in view.faults.items() if _limb_of(j) not in (None, limb)}
        own = {j: f for j, f in view.faults.items() if j not in elsewhere}
        result = safety.check_no_faults(own)
        if not result.accepted or not elsewhere:
            return result
        carried = self.healthy_carry(limb, view)
        if not carried.accepted:
            fault = safety.check_no_faults(elsewhere)
            return CommandResult.refuse(
                "fault", f"{fault.message}; {limb} may move only while the healthy grips carry "
                f"the robot, and {carried.message}",
            )
        return OK

    def faulted_limbs(self, view: ControlView) -> set[str]:
        """Limbs with a faulted servo: limp, so their grip anchors the foot but carries nothing."""
        return {limb for limb in map(_limb_of, view.faults) if limb is not None}

    def healthy_grips(self, view: ControlView, without: str | None = None) -> list[str]:
        """The firm grips of limbs without a faulted servo (those that carry load), less
        ``without``."""
        faulted = self.faulted_limbs(view)
        return [name for name in view.gripping if name != without and name not in faulted]

    def healthy_carry(self, without: str, view: ControlView) -> CommandResult:
        """Whether the healthy grips other than ``without``'s carry the robot now: enough of
        them, stable with margin (``_support`` below three) and every joint within its
        torque limit by the safety factor."""
        stance = self.healthy_grips(view, without)
        if len(stance) < 2:
            return CommandResult.refuse(
                "too_few_grips",
                f"only {len(stance)} healthy grip(s) ({', '.join(stance) or 'none'}) would "
                "carry the robot",
            )
        T, q = view.T_world_base, view.q_by_limb(self.description)
        names = ", ".join(stance)
        return safety.first_refusal(
            safety.check_stability(
                stance_support_margin_m(self.predictor, T, q, stance),
                self.limits.min_stability_margin_m, f"{names} alone would not hold the robot",
            ),
            safety.check_torques(
                self.predictor.torques_nm(T, q, stance), self.predictor.torque_limits_nm,
                self.limits.torque_safety_factor, f"with only {names} carrying the robot",
            ),
            CommandResult.ok(f"{names} carry the load"),
        )

    def _select(self, command: SelectSwingLimb, view: ControlView) -> CommandResult:
        if self.motion is not None and self.motion.limb not in (None, command.limb):
            return CommandResult.refuse(
                "busy", f"{self.motion.name} of {self.motion.limb} is running; stop it first"
            )
        self.swing_limb = command.limb
        return CommandResult.ok(f"{command.limb} is the swing limb")

    def _selected(self, limb: str, action: str) -> CommandResult:
        """The limb must be the selected swing limb."""
        if self.swing_limb != limb:
            selected = self.swing_limb or "none"
            return CommandResult.refuse(
                "limb_not_selected",
                f"{limb} is not the swing limb (selected: {selected}); "
                f"select it before you {action}",
            )
        return OK

    def _free_limb(self, limb: str, view: ControlView, action: str) -> CommandResult:
        """The limb must be the selected one and hold nothing, and nothing else may move."""
        selected = self._selected(limb, action)
        if not selected.accepted:
            return selected
        grip = view.grip.get(limb, "open")
        if grip in HOLDING_STATES or grip in ("closing", "slipped"):
            return CommandResult.refuse(
                "limb_gripping", f"{limb} is {grip}; release it before you {action}"
            )
        if grip == "opening" or limb in self.grippers:
            return CommandResult.refuse("busy", f"{limb}'s gripper is still moving")
        return OK

    # ---- swing ------------------------------------------------------------------------------
    def plan_swing(
        self, limb: str, point_world: FloatArray, normal_world: FloatArray, view: ControlView
    ) -> SwingPlan:
        """Check and time a swing of ``limb`` to a foothold [m, W] with its normal (W).

        The foothold against the known rock surface (not inside the rock, not off the scan),
        reach and joint limits along the whole path, the torques of the stance that carries
        the robot meanwhile, and its stability with the limb at the foothold.
        """
        T = view.T_world_base
        depth = self.surface.depth_below_surface(point_world)
        on_surface = safety.check_foothold_surface(
            limb, depth, self.settings.foothold_depth_tolerance_m, scanned=self.surface.scanned,
        )
        if on_surface.accepted and depth is not None and depth > 0.0:
            # a picked point in a dip of the rock: the palm comes to rest on the highest rock
            # under it, so that is where the foot is sent (aimed deeper, the servos would
            # press the palm into the rock with their whole stiffness)
            point_world = np.asarray(point_world, dtype=float) + depth * self.surface.normal
        result, segments = self.low_level.swing(
            limb, view.limb_q(self.description, limb), T, point_world, normal_world
        )
        if not segments:
            return SwingPlan(safety.first_refusal(on_surface, result), reachable=False)
        q_goal = segments[-1][1].goal
        q_by_limb = view.q_by_limb(self.description)
        stance = self.healthy_grips(view, limb)  # a faulted (limp) limb carries nothing
        recovering = bool(self.faulted_limbs(view) - {limb})
        worst_torques: dict[str, float] = {}
        for _, path in segments:  # the stance carries the swinging limb along its path
            q_by_limb[limb] = path.goal
            torques = self.predictor.torques_nm(T, q_by_limb, stance)
            for name, tau in torques.items():
                if abs(tau) >= abs(worst_torques.get(name, 0.0)):
                    worst_torques[name] = tau
        margins = self.predictor.margins_nm(worst_torques)
        q_by_limb[limb] = q_goal
        stability = stance_support_margin_m(self.predictor, T, q_by_limb, stance)
        enough = len(stance) >= 3 or (recovering and len(stance) >= 2)
        result = safety.first_refusal(
            on_surface,
            safety.check_torques(
                worst_torques, self.predictor.torque_limits_nm,
                self.limits.torque_safety_factor, "during the swing",
            ),
            safety.check_stability(
                stability, self.limits.min_stability_margin_m, f"while {limb} swings"
            )
            if enough
            else CommandResult.refuse(
                "too_few_grips",
                f"only {len(stance)} grip(s) ({', '.join(stance) or 'none'}) would hold the "
                f"robot while {limb} swings; at least 3 are needed",
            ),
            CommandResult.ok(
                f"swing {limb}: {sum(p.duration_s for _, p in segments):.1f} s"
            ),
        )
        return SwingPlan(
            result, True, q_goal, tuple(segments), margins,
            None if not math.isfinite(stability) else stability,
        )

    def swing_readiness(self, limb: str, view: ControlView) -> CommandResult:
        """Whether ``limb`` may swing now: torque on, no fault, selected, released, idle."""
        return safety.first_refusal(
            self._can_move(view, limb), self._free_limb(limb, view, "swing it"), self._idle()
        )

    def _set_foothold(self, command: SetFoothold, view: ControlView) -> CommandResult:
        result = self.swing_readiness(command.limb, view)
        if not result.accepted:
            return result
        plan = self.plan_swing(
            command.limb, np.array(command.point_world), np.array(command.normal_world), view
        )
        if not plan.result.accepted:
            return plan.result
        self.motion = JointPathPrimitive(
            "swing", command.limb, self.limbs[command.limb].joint_names, plan.segments, view.now_s,
            compliance_rad_per_nm=self.compliance_rad_per_nm,
            goal_offset=self._sag_offset(command.limb, view),
        )
        return plan.result

    def _sag_offset(self, limb: str, view: ControlView) -> Offset:
        """The goal offset that cancels ``limb``'s sag under its own weight (``_sag``)."""
        gravity_base = view.T_world_base[:3, :3].T @ np.asarray(self.settings.gravity_world)
        return free_limb_sag_offset(self.description, limb, self.compliance_rad_per_nm,
                                    gravity_base)

    def _idle(self) -> CommandResult:
        if self.motion is not None:
            return CommandResult.refuse(
                "busy", f"{self.motion.name} of {self.motion.limb or 'the base'} is running"
            )
        return OK

    # ---- jog --------------------------------------------------------------------------------
    def _jog(self, command: JogLimb, view: ControlView) -> CommandResult:
        velocity_world = np.array(command.velocity_world)
        result = safety.first_refusal(
            self._can_move(view, command.limb),
            self._free_limb(command.limb, view, "jog it"),
            safety.check_jog_speed(float(np.linalg.norm(velocity_world)), self.limits),
        )
        if not result.accepted:
            return result
        velocity_base = vector_world_to_base(view.T_world_base, velocity_world)
        if isinstance(self.motion, JogPrimitive) and self.motion.limb == command.limb:
            self.motion.renew(velocity_base, view.now_s)
            return CommandResult.ok(f"jog {command.limb} renewed")
        busy = self._idle()
        if not busy.accepted:
            return busy
        controller = self.limbs[command.limb]
        reach, start = self.low_level.jog(
            command.limb, view.limb_q(self.description, command.limb), view.T_world_base,
            velocity_world,
        )
        if start is None:
            return reach
        self.motion = JogPrimitive(
            command.limb, controller.joint_names, solve=controller.solve,
            unreachable=UnreachableError, foot_start_base=start.foot_base,
            normal_base=start.normal_base, velocity_base=start.velocity_base,
            start_s=view.now_s, expiry_s=self.settings.jog_expiry_s,
            goal_offset=self._sag_offset(command.limb, view),
        )
        return CommandResult.ok(
            f"jog {command.limb} at {100 * float(np.linalg.norm(velocity_world)):.1f} cm/s "
            f"for {self.settings.jog_expiry_s:.1f} s unless renewed"
        )

    # ---- base motion ------------------------------------------------------------------------
    def _move_base(self, command: MoveBase, view: ControlView) -> CommandResult:
        displacement_world = np.array(command.displacement_world)
        distance = float(np.linalg.norm(displacement_world))
        # a move into the rock is refused for what it is, whatever else is going on
        result = safety.first_refusal(
            self._can_move(view), self.check_base_path(view.T_world_base, displacement_world),
            self._idle(),
        )
        if not result.accepted:
            return result
        if self.grippers:
            return CommandResult.refuse(
                "busy", f"{', '.join(sorted(self.grippers))} gripper(s) still moving"
            )
        loose = [limb for limb in LIMB_NAMES if limb not in view.gripping]
        if loose:
            states = ", ".join(f"{limb} {view.grip.get(limb, 'open')}" for limb in loose)
            return CommandResult.refuse(
                "too_few_grips",
                f"the base moves only with all four grips verified by a pull test ({states})",
            )
        reach, plan = self.low_level.base_move(
            view.q_by_limb(self.description), view.T_world_base, displacement_world,
            command.duration_s or 0.0,
        )
        if plan is None:
            return reach
        stance = list(LIMB_NAMES)
        torques = self.predictor.torques_nm(plan.T_world_base_final, plan.q_final, stance)
        stability = self.predictor.margin_m(plan.T_world_base_final, plan.q_final, stance)
        result = safety.first_refusal(
            safety.check_torques(
                torques, self.predictor.torque_limits_nm, self.limits.torque_safety_factor,
                "at the end of the base move",
            ),
            safety.check_stability(
                stability, self.limits.min_stability_margin_m, "after the base move"
            ),
        )
        if not result.accepted:
            return result
        path = plan.path
        self.motion = JointPathPrimitive("move_base", None, plan.joints, [("move_base", path)],
                                         view.now_s,
                                         compliance_rad_per_nm=self.compliance_rad_per_nm,
                                         goal_offset=self._held_offset(plan.joints, path.start))
        return CommandResult.ok(
            f"moving the base {100 * distance:.1f} cm in {path.duration_s:.1f} s"
        )

    def _held_offset(
        self, joints: Sequence[str], q_start: FloatArray
    ) -> Offset | None:
        """The base move as a change of the held goals: what to add to its path's angles.

        A stance servo stands off its goal by the load it carries (its position loop is a
        spring; on the 60° wall the unreduced yaws stand 30-40 mrad off). A path that started
        from the measured angles would take that standoff out of every goal in one tick: the
        servos race to their new goals and the load sharing of the closed chain jumps, a jerk
        through every grip at the start of every base move. Moving the held goals by the
        path's change keeps what each servo carries. None when a goal is not yet known (then
        the path's angles are the goals).
        """
        if not all(name in self.goals for name in joints):
            return None
        offset = np.array([self.goals[name] for name in joints]) - np.asarray(q_start)

        def held(_q: FloatArray) -> FloatArray:
            return offset

        return held

    def check_base_path(
        self, T_world_base: FloatArray, displacement_world: FloatArray
    ) -> CommandResult:
        """The base's clearance from the known rock (map and wall plane) along a straight move
        of ``displacement_world`` [m, W], sampled every ``path_spacing_m``."""
        distance = float(np.linalg.norm(displacement_world))
        size = self.description.base.size_m
        samples = max(2, math.ceil(distance / self.settings.path_spacing_m) + 1)
        start = self.surface.box_clearance_m(T_world_base, size)
        along = min(
            self.surface.box_clearance_m(translated(T_world_base, s * displacement_world), size)
            for s in np.linspace(0.0, 1.0, samples)
        )
        return safety.check_base_clearance(along, start, self.settings.base_clearance_m, distance)

    # ---- grippers ---------------------------------------------------------------------------
    def _grip(self, command: Grip, view: ControlView) -> CommandResult:
        limb = command.limb
        gripper = f"{limb}_gripper"
        if not view.torque_enabled:
            return CommandResult.refuse("torque_off", "torque is off; turn it on to grip")
        if gripper in view.faults:
            return safety.check_no_faults({gripper: view.faults[gripper]})
        if view.grip.get(limb) in HOLDING_STATES:
            return CommandResult.refuse("limb_gripping", f"{limb} is already gripping")
        if view.grip.get(limb) == "slipped":
            return CommandResult.refuse(
                "limb_gripping",
                f"{limb}'s gripper is closed but holds nothing (slipped); release it, place it "
                "and grip again",
            )
        if self.motion is not None and self.motion.limb == limb:
            return CommandResult.refuse("busy", f"{limb} is still moving ({self.motion.name})")
        self._start_grip(limb, view.now_s)
        return CommandResult.ok(f"closing {limb}'s gripper")

    def _start_grip(self, limb: str, now_s: float) -> None:
        self.intent[limb] = "close"
        self.grippers[limb] = GripperPrimitive(
            "grip", limb, f"{limb}_gripper", target_rad=self._closed_rad,
            speed_rad_s=self.gripper_speed_rad_s,
            tolerance_rad=self.settings.gripper_tolerance_rad, start_s=now_s,
            stop_current_a=self.grip_current_a,
        )

    def margin_without(self, limb: str, view: ControlView) -> float:
        """Stability margin [m] of the firm grips other than ``limb``'s, at the present pose
        (below three grips the margin of their line or point, ``_support``)."""
        stance = [name for name in view.gripping if name != limb]
        return stance_support_margin_m(
            self.predictor, view.T_world_base, view.q_by_limb(self.description), stance
        )

    def _release(self, command: Release, view: ControlView) -> CommandResult:
        limb = command.limb
        result = safety.first_refusal(self._can_move(view), self._idle())
        if not result.accepted:
            return result
        selected = self._selected(limb, "release it")
        if not selected.accepted:
            return selected
        if limb in self.grippers:
            return CommandResult.refuse("busy", f"{limb}'s gripper is still moving")
        letting_go = sorted(name for name, p in self.grippers.items() if p.name == "release")
        if letting_go:  # its grip still reads closed while it hands over its load
            return CommandResult.refuse(
                "busy", f"{', '.join(letting_go)} is letting go; release one limb at a time"
            )
        holding = set(view.gripping)
        if view.grip.get(limb) in ("unverified", "slipped"):
            holding.add(limb)  # a grip not counted on may open if the verified ones suffice
        rule = safety.check_release(
            limb, holding, self.margin_without(limb, view), self.limits,
            override=command.override,
        )
        if not rule.accepted:
            return rule
        remaining = [name for name in view.gripping if name != limb]
        torques = self.predictor.torques_nm(
            view.T_world_base, view.q_by_limb(self.description), remaining
        )
        loads = safety.check_torques(
            torques, self.predictor.torque_limits_nm, self.limits.torque_safety_factor,
            f"once {limb} lets go",
        )
        if not loads.accepted:
            return loads
        unload_s = self._start_unload(limb, view)
        if unload_s == 0:
            self.intent[limb] = "open"  # else once the load is handed over (``step``)
        self.grippers[limb] = GripperPrimitive(
            "release", limb, f"{limb}_gripper", target_rad=self.open_rad,
            speed_rad_s=self.gripper_speed_rad_s,
            tolerance_rad=self.settings.gripper_tolerance_rad, start_s=view.now_s,
            delay_s=unload_s,
        )
        return rule

    def _start_unload(self, limb: str, view: ControlView) -> float:
        """Hand ``limb``'s load to the other grips before its gripper opens; the seconds
        that takes (0: nothing to hand over, or no goals known yet).

        A stance limb's servos stand off their goals by the load they carry (2 A in a pitch,
        30-40 mrad in a yaw). Opened with those goals, the free palm springs towards them into
        the rock and stays pressed there: the largest draw of a gait cycle, and a jolt through
        the other grips as the load leaves at once. Moved first, over ``release_unload_s``, to
        the angles it stands at plus the offset that carries its own weight (``_sag``), the
        limb lets go of nothing but its palm.
        """
        duration = self.settings.release_unload_s
        names = self.description.limb(limb).joint_names
        if duration <= 0 or not all(n in self.goals and n in view.positions_rad for n in names):
            return 0.0
        held = np.array([self.goals[n] for n in names])
        self.unloading[limb] = Unload(tuple(names), held, self._sag_offset(limb, view),
                                      view.now_s, duration)
        return duration

    # ---- stop, torque, recovery -------------------------------------------------------------
    def _stop(self, command: Stop, view: ControlView) -> CommandResult:
        self.freeze("stopped by the operator", view.now_s)
        return CommandResult.ok(
            "stopped: holding position, grippers stay closed (an opening one closes again), "
            "torque on"
        )

    def loaded_grips(self, view: ControlView) -> list[str]:
        """Holding limbs that carry load: a joint's measured torque at least
        ``hanging_torque_nm`` (every holding limb when the torques are not known)."""
        loaded = []
        for limb in LIMB_NAMES:
            if view.grip.get(limb) not in HOLDING_STATES:
                continue
            joints = self.description.limb(limb).joint_names
            torques = [view.torques_nm.get(joint) for joint in joints]
            if any(tau is None or abs(tau) >= self.settings.hanging_torque_nm
                   for tau in torques):
                loaded.append(limb)
        return loaded

    def _torque_off(self, command: TorqueOff, view: ControlView) -> CommandResult:
        if command.confirm is not True:
            return CommandResult.refuse(
                "not_confirmed",
                "cutting torque lets the joints go limp; send it again with confirm=true",
            )
        hanging = self.loaded_grips(view) if view.torque_enabled else []
        if hanging and command.held_by_person is not True:
            return CommandResult.refuse(
                "hanging",
                f"the robot hangs on the wall ({', '.join(hanging)} grip and carry its weight): "
                "torque off would let the limbs sag and wrench the grips; put it on a support "
                "first, or hold it and send torque_off again with held_by_person=true",
            )
        self.freeze("torque off")
        self.grippers.clear()
        self.bus_requests.append(BusRequest("torque_off"))
        if hanging:
            return CommandResult.ok(
                "torque off on every servo while a person holds the robot (the worm-geared "
                "grips keep holding)"
            )
        return CommandResult.ok("torque off on every servo (the worm-geared grips keep holding)")

    def _torque_on(self, command: TorqueOn, view: ControlView) -> CommandResult:
        if view.torque_enabled:
            return CommandResult.ok("torque is already on")
        self.bus_requests.append(BusRequest("torque_on"))
        return CommandResult.ok("torque on, holding the present positions")

    def _reboot(self, command: RebootJoint, view: ControlView) -> CommandResult:
        """The ways a faulted servo may come back (docs/architecture.md, "Ways back"): a
        gripper at any time (its worm holds the grip unpowered); a joint while the healthy
        grips of the other limbs carry the robot; or, for a gripping limb, when the stance its
        torque comes back into (its grip and the healthy others) carries the robot within
        every torque limit and with margin."""
        joint = command.joint
        if joint not in view.positions_rad:
            return CommandResult.refuse("unknown_joint", f"no servo named {joint!r}")
        limb = safety.limb_of(joint)
        if joint not in view.faults:
            return CommandResult.refuse(
                "bad_command", f"{joint} is not faulted; nothing to recover"
            )
        if joint == self.description.limb(limb).gripper_name:
            result = CommandResult.ok(
                f"rebooting {joint}: its worm gear holds {limb}'s gripper where it is meanwhile"
            )
        else:
            result = self._reboot_rule(joint, limb, view)
        if not result.accepted:
            return result
        self.bus_requests.append(BusRequest("reboot", joint))
        return result

    def _reboot_rule(self, joint: str, limb: str, view: ControlView) -> CommandResult:
        carried = self.healthy_carry(limb, view)
        if carried.accepted:
            return CommandResult.ok(f"rebooting {joint}: {carried.message}")
        if limb in view.gripping:
            stance = [*self.healthy_grips(view, limb), limb]
            T, q = view.T_world_base, view.q_by_limb(self.description)
            back = safety.first_refusal(
                safety.check_stability(
                    stance_support_margin_m(self.predictor, T, q, stance),
                    self.limits.min_stability_margin_m, f"once {joint} holds again",
                ),
                safety.check_torques(
                    self.predictor.torques_nm(T, q, stance), self.predictor.torque_limits_nm,
                    self.limits.torque_safety_factor, f"once {joint} holds again",
                ),
            )
            if back.accepted:
                return CommandResult.ok(
                    f"rebooting {joint}: once its torque is back, {', '.join(stance)} carry "
                    f"the robot within their limits ({carried.message} meanwhile, as now)"
                )
            return CommandResult.refuse(
                back.code, f"cannot reboot {joint}: {carried.message}, and {back.message}; "
                "grip the free limb first (set_foothold, then grip)",
            )
        loose = [name for name in LIMB_NAMES if name != limb and name not in view.gripping]
        hint = (f"grip {', '.join(loose)} first (set_foothold, then grip)" if loose
                else "let the healthy limbs carry more first")
        return CommandResult.refuse(
            "too_few_grips",
            f"cannot reboot {joint}: the other limbs do not carry {limb}'s load "
            f"({carried.message}); {hint}",
        )
