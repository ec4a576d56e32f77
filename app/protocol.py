"""The whole wire protocol between a client (console, script, status page) and the robot server.

Every message is one JSON object in one WebSocket text frame on ``/ws``, a pydantic model with a
literal ``type``. Client messages form the discriminated union :data:`ClientMessage`, server
messages :data:`ServerMessage`. Units are SI, frames are in the field names (``_world`` is the
world frame W, ``_base`` the base frame B, see ``docs/architecture.md``).

Message flow
------------
1. The client connects and sends :class:`Hello` first (``version`` = :data:`PROTOCOL_VERSION`,
   optional control ``token``). A wrong version, a first message that is not a hello, or a
   malformed hello gets :class:`HelloRefused` and the socket is closed (code
   :data:`CLOSE_REFUSED`).
2. The server answers :class:`Welcome` (session id, the client's role, telemetry rate) and then a
   :class:`LeaseState`. With the right token and a free lease the client is the ``controller``;
   otherwise it is an ``observer``. An observer may later send :class:`TakeControl` with the token.
   A wrong token is refused (observers connect without one). :class:`Stop` needs the token but
   not the lease: any client that showed the token can stop the robot.
3. The server streams :class:`Telemetry` to every client at the configured rate (50 Hz default).
4. Every command (anything with an ``id``) gets exactly one :class:`Ack`: ``accepted`` or refused
   with a machine-readable ``code`` (see :class:`RefusalCode`; codes from the robot's own checks
   are passed through) and a human ``message``. A :class:`PreviewFoothold` request gets its
   :class:`Ack` followed by a :class:`FootholdPreview` carrying the same ``id``.
   A message that cannot be parsed gets an ``Ack`` with ``accepted=false`` and the ``id`` if one
   could be read; nothing reaches the robot.
5. The controller sends :class:`Heartbeat` at least every 0.2 s. Without any message from the
   controller for :data:`HEARTBEAT_TIMEOUT_S` the server stops the robot (freeze and hold, grips
   stay closed) and frees the lease; a :class:`LeaseState` tells every client. Reconnecting never
   replays old commands: the server keeps no command queue across connections.
6. :class:`JogLimb` is a reference velocity that expires after :data:`JOG_EXPIRY_S` unless renewed
   by another ``jog_limb`` for the same limb.
"""

from __future__ import annotations

import json
import math
from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
)

__all__ = [
    "ACK_CODES",
    "CLIENT_TYPES",
    "MAX_CLIMB_GOAL_M",
    "MAX_PLAN_STEPS",
    "ClimbPhase",
    "ClimbPlan",
    "ClimbProgress",
    "ExecutePlan",
    "FootholdSuggestions",
    "PlanClimb",
    "PlanControl",
    "PlannedStep",
    "SuggestFootholds",
    "SuggestedFoothold",
    "CLOSE_REFUSED",
    "HEARTBEAT_TIMEOUT_S",
    "JOG_EXPIRY_S",
    "JOINT_NAMES",
    "LIMB_NAMES",
    "MAX_BASE_STEP_M",
    "MAX_COORDINATE_M",
    "MAX_JOG_SPEED_M_S",
    "PROTOCOL_ONLY_GRIP_STATES",
    "PROTOCOL_VERSION",
    "ROBOT_REFUSAL_CODES",
    "UNIT_NORMAL_TOLERANCE",
    "Ack",
    "ClientMessage",
    "Command",
    "FaultReport",
    "FootholdPreview",
    "GRIP_STATES",
    "BiteState",
    "GripState",
    "Grip",
    "Heartbeat",
    "Hello",
    "HelloRefused",
    "JogLimb",
    "JointName",
    "JointTelemetry",
    "LeaseState",
    "LimbName",
    "LimbTelemetry",
    "MoveBase",
    "PreviewFoothold",
    "PrimitiveStatus",
    "ProtocolError",
    "PullTest",
    "PullTestResult",
    "RebootJoint",
    "RefusalCode",
    "Release",
    "Role",
    "SelectSwingLimb",
    "ServerMessage",
    "SetFoothold",
    "SimGripTruth",
    "SimTruth",
    "Stop",
    "TakeControl",
    "Telemetry",
    "TorqueOff",
    "TorqueOn",
    "Welcome",
    "encode",
    "json_schemas",
    "parse_client_message",
    "parse_server_message",
]

PROTOCOL_VERSION = 2
"""Bumped on any incompatible change; checked in the hello."""

HEARTBEAT_TIMEOUT_S = 0.5
"""Silence from the controller after which the server stops the robot and frees the lease [s]."""

JOG_EXPIRY_S = 0.5
"""A jog reference velocity holds this long unless renewed [s]."""

MAX_JOG_SPEED_M_S = 0.05
"""Largest foot reference speed a jog may ask for [m/s] (per component and in norm)."""

MAX_BASE_STEP_M = 0.10
"""Largest base displacement one move_base may ask for [m]."""

MAX_COORDINATE_M = 100.0
"""Bound on any position coordinate [m]; a foothold farther away is a typo, not a target."""

UNIT_NORMAL_TOLERANCE = 1e-3
"""How far from 1 a surface normal's length may be before it is refused."""

CLOSE_REFUSED = 4001
"""WebSocket close code after a :class:`HelloRefused`."""

LimbName = Literal["limb_0", "limb_1", "limb_2", "limb_3"]
LIMB_NAMES: tuple[LimbName, ...] = ("limb_0", "limb_1", "limb_2", "limb_3")

JointName = Literal[
    "limb_0_yaw", "limb_0_pitch1", "limb_0_pitch2", "limb_0_wrist", "limb_0_gripper",
    "limb_1_yaw", "limb_1_pitch1", "limb_1_pitch2", "limb_1_wrist", "limb_1_gripper",
    "limb_2_yaw", "limb_2_pitch1", "limb_2_pitch2", "limb_2_wrist", "limb_2_gripper",
    "limb_3_yaw", "limb_3_pitch1", "limb_3_pitch2", "limb_3_wrist", "limb_3_gripper",
]  # fmt: skip
"""Every servo on the chain: 4 joints and the gripper servo of each limb."""
JOINT_NAMES: tuple[JointName, ...] = tuple(
    f"{limb}_{part}"  # type: ignore[misc]
    for limb in LIMB_NAMES
    for part in ("yaw", "pitch1", "pitch2", "wrist", "gripper")
)

Role = Literal["controller", "observer"]
# ---- grip belief (branch belief, issue #11: what the robot believes about its grips) -------
GripState = Literal[
    "open", "closing", "unverified", "verified", "slipped", "opening", "unknown",
    "gripped", "slipping",
]
"""As robot.control estimates it (:data:`GRIP_STATES`, the one vocabulary): ``open``;
``closing``; ``unverified`` (closed and bitten, pull test not yet passed: not counted on);
``verified`` (a pull test passed: the only state the release interlock, the stability margin
and the reboot check count); ``slipped`` (closed on nothing, a failed pull test or a detected
slip: holds nothing); ``opening``; ``unknown`` (a value this protocol does not know).
``gripped`` and ``slipping`` are the pre-#11 words, only read from old recordings."""
GRIP_STATES: tuple[str, ...] = (
    "open", "closing", "unverified", "verified", "slipped", "opening",
)
"""The grip states the robot sends now (robot.control's vocabulary, tested equal)."""
BiteState = Literal["none", "weak", "firm"]
"""What the gripper servo felt while closing: no current rise (closed on nothing), a current
rise that never reached the stop current before full closure (weak), or the stop current (firm)."""
PullTestResult = Literal["passed", "failed"]
# ---- end grip belief

Coordinate = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]
PointM = tuple[Coordinate, Coordinate, Coordinate]
UnitComponent = Annotated[float, Field(allow_inf_nan=False, ge=-1.0 - UNIT_NORMAL_TOLERANCE,
                                       le=1.0 + UNIT_NORMAL_TOLERANCE)]
JogComponent = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_JOG_SPEED_M_S,
                                      le=MAX_JOG_SPEED_M_S)]
BaseStepComponent = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_BASE_STEP_M,
                                           le=MAX_BASE_STEP_M)]
CommandId = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:\-]+$")]
Token = Annotated[str, Field(min_length=1, max_length=256)]


def _unit(value: tuple[float, float, float]) -> tuple[float, float, float]:
    norm = math.sqrt(sum(c * c for c in value))
    if abs(norm - 1.0) > UNIT_NORMAL_TOLERANCE:
        raise ValueError(f"normal must be a unit vector (length {norm:.4g})")
    return (value[0] / norm, value[1] / norm, value[2] / norm)


def _strictly_true(value: object) -> Literal[True]:
    # sec (#9): a Literal[True] also takes 1 and 1.0 (they equal True); a confirmation must
    # be the JSON literal true
    if value is not True:
        raise ValueError("confirm must be the JSON literal true")
    return True


def _norm_at_most(limit: float, what: str) -> AfterValidator:
    def check(value: tuple[float, float, float]) -> tuple[float, float, float]:
        norm = math.sqrt(sum(c * c for c in value))
        if norm > limit:
            raise ValueError(f"{what} {norm:.4g} exceeds {limit}")
        return value

    return AfterValidator(check)


UnitVector = Annotated[tuple[UnitComponent, UnitComponent, UnitComponent], AfterValidator(_unit)]
"""A direction; its length must be 1 within :data:`UNIT_NORMAL_TOLERANCE` (then normalised)."""
JogVelocity = Annotated[tuple[JogComponent, JogComponent, JogComponent],
                        _norm_at_most(MAX_JOG_SPEED_M_S, "jog speed [m/s]")]
BaseStep = Annotated[tuple[BaseStepComponent, BaseStepComponent, BaseStepComponent],
                     _norm_at_most(MAX_BASE_STEP_M, "base step [m]")]


class RefusalCode(StrEnum):
    """Why the server refused a message (the robot's own checks add codes of their own)."""

    MALFORMED = "malformed"  # not JSON, not an object, or no/invalid ``type`` field
    UNKNOWN_TYPE = "unknown_type"  # ``type`` is not a client message
    INVALID_VALUE = "invalid_value"  # a field is missing, extra, out of range or of the wrong kind
    WRONG_VERSION = "wrong_version"  # hello with another protocol version
    HELLO_REQUIRED = "hello_required"  # first message was not a hello, or a second hello
    BAD_TOKEN = "bad_token"  # control token wrong
    NO_LEASE = "no_lease"  # an observer sent a command that needs control
    LEASE_TAKEN = "lease_taken"  # another client holds control
    ROBOT_UNAVAILABLE = "robot_unavailable"  # the robot system is not running
    BUSY = "busy"  # the command queue is full; nothing was enqueued
    INTERNAL_ERROR = "internal_error"  # the server failed on the command (a bug); nothing moved
    # sec (#9): wrong tokens are throttled per address
    RATE_LIMITED = "rate_limited"  # too many wrong tokens from this address; nothing compared


# ------------------------------------------------------------- api: one vocabulary (issue 13)
# robot.control's own words, written out here because the protocol never imports ``robot``;
# tests/app/test_vocabulary.py pins each to robot.control's, so neither side drifts alone.

ROBOT_REFUSAL_CODES: frozenset[str] = frozenset({
    "bad_command", "unknown_limb", "unknown_joint", "unreachable", "joint_limit", "torque_limit",
    "stability", "too_few_grips", "limb_not_selected", "limb_gripping", "limb_not_gripping",
    "too_fast", "busy", "fault", "not_confirmed", "torque_off", "not_running",
    # safety (#11): the checks against the rock, and torque off while hanging
    "inside_terrain", "off_scan", "terrain_clearance", "hanging",
})
"""The refusal codes of robot.control's checks (``robot.control.commands.REFUSAL_CODES`` less
``"ok"``), passed through in :attr:`Ack.code` and :attr:`FootholdPreview.code`."""

ACK_CODES: frozenset[str] = frozenset(code.value for code in RefusalCode) | ROBOT_REFUSAL_CODES
"""Every code a refused :class:`Ack` may carry: the server's :class:`RefusalCode` and the
robot's :data:`ROBOT_REFUSAL_CODES`."""

PROTOCOL_ONLY_GRIP_STATES: frozenset[str] = frozenset({"unknown", "gripped", "slipping"})
"""Grip states the protocol has and robot.control does not: ``unknown`` is what the server sends
for a state it cannot name (a newer robot); ``gripped`` and ``slipping`` are the pre-#11 words,
read from old recordings only (merge of belief and api). Every other :data:`GripState` is
robot.control's."""


class _Message(BaseModel):
    """Strict, frozen, no extra fields: a wrong field is an error, never silently dropped."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class _Command(_Message):
    """A client command: it carries a client ``id`` and gets exactly one :class:`Ack`."""

    id: CommandId


# ---------------------------------------------------------------- client -> server


class Hello(_Message):
    """First message of every connection: protocol version and, to control, the token.

    With the token the client takes the lease if it is free, unless ``observe`` is set: then it
    only watches, but may still send :class:`Stop` (a status page's stop button).
    """

    type: Literal["hello"] = "hello"
    version: int
    token: Token | None = None
    observe: bool = False
    client: Annotated[str, Field(max_length=64)] = ""


class TakeControl(_Command):
    """An observer asks for the control lease (needs the token; refused while someone holds it)."""

    type: Literal["take_control"] = "take_control"
    token: Token


class SelectSwingLimb(_Command):
    """Choose the limb the next foothold, jog, grip and release apply to by default."""

    type: Literal["select_swing_limb"] = "select_swing_limb"
    limb: LimbName


class SetFoothold(_Command):
    """Swing ``limb`` to ``point_world_m`` [m, W] with the palm on a surface of unit normal
    ``normal_world`` (outward, W). The robot checks reach, limits, torques and stability."""

    type: Literal["set_foothold"] = "set_foothold"
    limb: LimbName
    point_world_m: PointM
    normal_world: UnitVector


class PreviewFoothold(_Command):
    """Ask what a :class:`SetFoothold` would do, without moving.

    Answered by an :class:`Ack`, then a :class:`FootholdPreview` with the same ``id``.
    """

    type: Literal["preview_foothold"] = "preview_foothold"
    limb: LimbName
    point_world_m: PointM
    normal_world: UnitVector


class JogLimb(_Command):
    """Move ``limb``'s foot at reference velocity ``velocity_world_m_s`` [m/s, W] for
    :data:`JOG_EXPIRY_S` unless renewed; zero velocity holds the foot."""

    type: Literal["jog_limb"] = "jog_limb"
    limb: LimbName
    velocity_world_m_s: JogVelocity


class MoveBase(_Command):
    """Move the base by ``displacement_world_m`` [m, W] with all grips holding; ``duration_s``
    [s] (optional) stretches the motion beyond the fastest one the joint limits allow."""

    type: Literal["move_base"] = "move_base"
    displacement_world_m: BaseStep
    duration_s: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=600.0)] | None = None


class Grip(_Command):
    """Close ``limb``'s gripper (bite, then hook)."""

    type: Literal["grip"] = "grip"
    limb: LimbName


class Release(_Command):
    """Open ``limb``'s gripper. Refused unless the remaining grips keep the robot stable with
    margin; ``override_min_grips`` allows fewer than three grips (still needs stability)."""

    type: Literal["release"] = "release"
    limb: LimbName
    override_min_grips: bool = False


class Stop(_Command):
    """Freeze and hold: motion stops, grippers stay closed, torque stays on."""

    type: Literal["stop"] = "stop"


class TorqueOff(_Command):
    """Cut torque on every servo. Deliberate: ``confirm`` must be ``true``.

    While the robot hangs on the wall the robot refuses it (code ``hanging``) unless
    ``held_by_person`` is ``true``: the operator says explicitly that a person holds the robot.
    """

    type: Literal["torque_off"] = "torque_off"
    confirm: Annotated[Literal[True], BeforeValidator(_strictly_true)]
    # --- safety (#11): torque off while hanging needs an explicit word that a person holds it
    held_by_person: bool = False
    """Strictly a JSON boolean (the model is strict: ``1`` or ``"true"`` is refused)."""


class TorqueOn(_Command):
    """Bring torque back on every servo, holding the present positions."""

    type: Literal["torque_on"] = "torque_on"


class RebootJoint(_Command):
    """Reboot a faulted servo; the robot restores mode, limits and goal before torque returns."""

    type: Literal["reboot_joint"] = "reboot_joint"
    joint: JointName


# ---- grip belief (branch belief, issue #11)
class PullTest(_Command):
    """Load ``limb``'s closed grip step by step and watch its foot and joint loads; only a
    passed pull test makes a grip ``verified``. The robot runs one by itself after every grip."""

    type: Literal["pull_test"] = "pull_test"
    limb: LimbName
# ---- end grip belief


class Heartbeat(_Command):
    """Keeps the lease alive; send at least every 0.2 s (timeout :data:`HEARTBEAT_TIMEOUT_S`)."""

    type: Literal["heartbeat"] = "heartbeat"


# ---------------------------------------------------------------- planner (branch planner, #12)
MAX_CLIMB_GOAL_M = 10.0
"""The farthest climb goal [m] a plan request may ask for."""
MAX_PLAN_STEPS = 50
"""The most steps one :class:`PlanClimb` answer carries."""


class SuggestFootholds(_Command):
    """Ask for the best footholds for ``limb`` towards a goal: ``goal_world_m`` [m, W] or
    ``up_m`` up the slope (default 0.3 m). Answered by an :class:`Ack`, then
    :class:`FootholdSuggestions` with the same ``id``."""

    type: Literal["suggest_footholds"] = "suggest_footholds"
    limb: LimbName
    goal_world_m: PointM | None = None
    up_m: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=MAX_CLIMB_GOAL_M)] | None = None
    count: Annotated[int, Field(ge=1, le=5)] = 3


class PlanClimb(_Command):
    """Ask for a plan towards ``goal_world_m`` [m, W] or ``up_m`` up the slope (one of them;
    default 0.3 m up). Answered by an :class:`Ack`, then :class:`ClimbPlan`. The plan becomes
    the one :class:`ExecutePlan` runs (replanned from the estimate after every step)."""

    type: Literal["plan_climb"] = "plan_climb"
    goal_world_m: PointM | None = None
    up_m: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=MAX_CLIMB_GOAL_M)] | None = None
    max_steps: Annotated[int, Field(ge=1, le=MAX_PLAN_STEPS)] = 10


class ExecutePlan(_Command):
    """Carry out the last plan's goal, supervised. ``step``: each step waits for one
    :class:`PlanControl` ``confirm``. ``run``: continuous; it pauses on any refusal, fault,
    slip, failed grip, lost heartbeat or STOP and resumes only on ``resume``."""

    type: Literal["execute_plan"] = "execute_plan"
    mode: Literal["step", "run"]


class PlanControl(_Command):
    """Steer the execution: ``confirm`` the next step (step mode), ``pause``, ``resume``
    (after a pause; the mode stays), ``abort`` (the robot stops and holds)."""

    type: Literal["plan_control"] = "plan_control"
    action: Literal["confirm", "pause", "resume", "abort"]


Command = Annotated[
    TakeControl | SelectSwingLimb | SetFoothold | PreviewFoothold | JogLimb | MoveBase | Grip
    | Release | Stop | TorqueOff | TorqueOn | RebootJoint | Heartbeat | PullTest
    | SuggestFootholds | PlanClimb | ExecutePlan | PlanControl,  # planner (#12)
    Field(discriminator="type"),
]
"""Every client message that carries an ``id`` and gets an :class:`Ack`."""

ClientMessage = Annotated[
    Hello | TakeControl | SelectSwingLimb | SetFoothold | PreviewFoothold | JogLimb | MoveBase
    | Grip | Release | Stop | TorqueOff | TorqueOn | RebootJoint | Heartbeat | PullTest
    | SuggestFootholds | PlanClimb | ExecutePlan | PlanControl,  # planner (#12)
    Field(discriminator="type"),
]
"""Anything a client may send."""


# ---------------------------------------------------------------- server -> client


class Welcome(_Message):
    """Answer to an accepted hello."""

    type: Literal["welcome"] = "welcome"
    version: int = PROTOCOL_VERSION
    session_id: str
    role: Role
    telemetry_rate_hz: float
    limbs: tuple[LimbName, ...] = LIMB_NAMES
    joints: tuple[JointName, ...] = JOINT_NAMES
    # -- world (#11, the one wall frame): the console builds graspability.WallFrame from this
    wall_incline_deg: float | None = Field(default=None, ge=0.0, le=90.0)
    """Incline of the wall through W's origin [deg] (``graspability.WallFrame``); None when the
    server does not know it (an old server)."""


class HelloRefused(_Message):
    """Answer to a bad first message; the server closes the socket right after."""

    type: Literal["hello_refused"] = "hello_refused"
    code: str
    message: str
    server_version: int = PROTOCOL_VERSION


class LeaseState(_Message):
    """Sent to a client whenever its role or the lease holder changes."""

    type: Literal["lease"] = "lease"
    role: Role
    controlled: bool
    reason: str = ""


class Ack(_Message):
    """The one answer to every command: accepted, or refused with ``code`` and ``message``."""

    type: Literal["ack"] = "ack"
    id: str | None
    command: str | None = None
    accepted: bool
    code: str | None = None
    message: str = ""


class FootholdPreview(_Message):
    """What a foothold would do: reach, graspability, predicted stability and torque margins."""

    type: Literal["foothold_preview"] = "foothold_preview"
    id: str
    limb: LimbName
    point_world_m: tuple[float, float, float]
    reachable: bool
    feasible: bool
    code: str | None = None
    message: str = ""
    joint_positions_rad: dict[str, float] | None = None
    graspability_score: float | None = None
    graspable: bool | None = None
    stability_margin_m: float | None = None
    min_torque_margin_nm: float | None = None
    torque_margins_nm: dict[str, float] | None = None


class JointTelemetry(_Message):
    """One servo's state, in joint units (after the reducer)."""

    name: str
    position_rad: float
    velocity_rad_s: float
    current_a: float
    torque_nm: float
    torque_limit_nm: float | None = None
    torque_margin_nm: float | None = None
    temperature_c: float | None = None
    power_w: float | None = None
    torque_enabled: bool | None = None
    fault: str | None = None


class LimbTelemetry(_Message):
    """Contact and grip of one limb's foot."""

    limb: LimbName
    contact: bool
    grip: GripState
    foot_world_m: tuple[float, float, float] | None = None
    # ---- grip belief (branch belief, issue #11)
    bite: BiteState | None = None
    """What the gripper felt while it last closed (None while open)."""
    pull_test: PullTestResult | None = None
    """The last pull test of this grip (None: none since it closed)."""
    grip_reason: str = ""
    """Why the grip is in its state, in words (``pull test passed: foot moved 0.4 mm ...``)."""
    drift_m: float | None = None
    """How far the foot moved from where it gripped, relative to the other anchored feet [m]."""
    # ---- end grip belief


class FaultReport(_Message):
    """An active servo or safety fault."""

    source: str
    code: str
    message: str


class PrimitiveStatus(_Message):
    """The motion primitive the robot is executing."""

    name: str
    limb: str | None = None
    progress: Annotated[float, Field(ge=0.0, le=1.0)]
    # ---- grip belief (branch belief, issue #11): a pull test's step and what it measured
    detail: str = ""


# ---------------------------------------------------------------- planner replies (#12)
class SuggestedFoothold(_Message):
    """One proposed foothold and what the checks predict for it (``rank``: higher is better)."""

    point_world_m: tuple[float, float, float]
    normal_world: tuple[float, float, float]
    graspability_score: float
    progress_m: float
    stability_margin_m: float
    stability_after_m: float
    min_torque_margin_nm: float
    rank: float


class FootholdSuggestions(_Message):
    """The best footholds for a limb (best first), or why there is none (``reason``)."""

    type: Literal["foothold_suggestions"] = "foothold_suggestions"
    id: str
    limb: LimbName
    options: tuple[SuggestedFoothold, ...] = ()
    reason: str = ""


class PlannedStep(_Message):
    """One step of a plan: a swing of ``limb`` to ``point_world_m``, or a base move by
    ``displacement_world_m`` [m, W], with the margins the checks predict."""

    kind: Literal["swing", "base"]
    limb: LimbName | None = None
    point_world_m: tuple[float, float, float] | None = None
    normal_world: tuple[float, float, float] | None = None
    displacement_world_m: tuple[float, float, float] | None = None
    stability_margin_m: float | None = None
    stability_after_m: float | None = None
    min_torque_margin_nm: float | None = None
    graspability_score: float | None = None
    duration_s: float = 0.0
    why: str = ""


class ClimbPlan(_Message):
    """Ordered steps towards the goal; ``stopped_because`` says why the plan ends there."""

    type: Literal["climb_plan"] = "climb_plan"
    id: str
    goal_world_m: tuple[float, float, float]
    steps: tuple[PlannedStep, ...] = ()
    reached: bool = False
    remaining_m: float | None = None
    stopped_because: str = ""


ClimbPhase = Literal["idle", "waiting_confirmation", "running", "paused", "done", "aborted"]


class ClimbProgress(_Message):
    """The supervised execution, in every telemetry message while a plan exists."""

    phase: ClimbPhase
    mode: Literal["step", "run"] | None = None
    steps_done: int = 0
    climbed_m: float = 0.0
    remaining_m: float | None = None
    current: PlannedStep | None = None
    step_phase: str = ""
    pause_reason: str = ""
    operator_actions: int = 0


class Telemetry(_Message):
    """One snapshot of the robot, streamed at the telemetry rate."""

    type: Literal["telemetry"] = "telemetry"
    seq: int
    time_s: float
    """Seconds since the session started (server clock)."""
    joints: tuple[JointTelemetry, ...]
    power_total_w: float | None = None
    faults: tuple[FaultReport, ...] = ()
    T_world_base: tuple[tuple[float, float, float, float], ...] | None = None
    """Base pose as a 4x4 row-major homogeneous transform (base frame B in world W)."""
    limbs: tuple[LimbTelemetry, ...] = ()
    stability_margin_m: float | None = None
    primitive: PrimitiveStatus | None = None
    swing_limb: LimbName | None = None
    controlled: bool = False
    last_event: str = ""
    """What the robot last did or refused on its own (a fault stop, a slipping grip), in words."""
    climb: ClimbProgress | None = None  # planner (#12): the supervised climb, if any


# -- world (#11): the simulated world's truth, on a channel of its own (sim only) -------------
# Published by app/server/_truth.py at a low rate and recorded as /sim/truth; never fed to the
# robot's control, which sees only what hardware measures. Clients that do not know it ignore it.


class SimGripTruth(_Message):
    """One grip as the simulated world knows it (not as the robot believes it)."""

    limb: LimbName
    state: Literal["gripped", "open", "slipped"]
    foot_world_m: tuple[float, float, float]
    force_world_n: tuple[float, float, float] | None = None
    """Force the rock applies on the foot [N, W]; None when not held."""
    moment_world_nm: tuple[float, float, float] | None = None
    load_n: float | None = None
    capacity_n: float | None = None
    capacity_nm: float | None = None
    score: float | None = None
    """Best score under the palm [percent] (the map's)."""
    hold: Literal["sound", "brittle", "slippery", "broken"] | None = None
    """What the rock really is (hidden from the map and the control)."""


class SimTruth(_Message):
    """The simulated world's truth, for tests, recordings and the console's truth overlay."""

    type: Literal["sim_truth"] = "sim_truth"
    seq: int
    time_s: float
    """Seconds since the session started (server clock)."""
    sim_time_s: float
    """Simulated time [s] of the emulated chain."""
    sim_lag_s: float
    """How far simulated time is behind the wall clock [s] (a busy host)."""
    sim_dropped_s: float = 0.0
    fallen: bool
    T_world_base: tuple[tuple[float, float, float, float], ...]
    grips: tuple[SimGripTruth, ...]
    supply_power_w: float
    """What the servos draw from the 12 V supply [W]."""
    joint_torques_nm: dict[str, float] = Field(default_factory=dict)
    events: tuple[str, ...] = ()
    """What happened in the world since the previous message (slips, falls), in words."""


ServerMessage = Annotated[
    Welcome | HelloRefused | LeaseState | Ack | FootholdPreview | Telemetry | SimTruth
    | FootholdSuggestions | ClimbPlan,  # planner (#12)
    Field(discriminator="type"),
]
"""Anything the server sends."""


_CLIENT_ADAPTER: TypeAdapter[Any] = TypeAdapter(ClientMessage)
_SERVER_ADAPTER: TypeAdapter[Any] = TypeAdapter(ServerMessage)
CLIENT_TYPES: frozenset[str] = frozenset(
    model.model_fields["type"].default
    for model in (Hello, TakeControl, SelectSwingLimb, SetFoothold, PreviewFoothold, JogLimb,
                  MoveBase, Grip, Release, Stop, TorqueOff, TorqueOn, RebootJoint, Heartbeat,
                  PullTest,
                  SuggestFootholds, PlanClimb, ExecutePlan, PlanControl)  # planner (#12)
)
_MAX_MESSAGE_CHARS = 16_384


class ProtocolError(ValueError):
    """A client message that cannot be accepted; ``code`` is a :class:`RefusalCode`.

    ``message_id`` and ``message_type`` are what could be read of the offending message.
    """

    def __init__(self, code: RefusalCode, message: str, *, message_id: str | None = None,
                 message_type: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message_id = message_id
        self.message_type = message_type


def _describe(error: ValidationError) -> str:
    parts = []
    for item in error.errors()[:3]:
        where = ".".join(str(p) for p in item["loc"][1:]) or "message"
        parts.append(f"{where}: {item['msg']}")
    return "; ".join(parts)


def parse_client_message(raw: str | bytes) -> Hello | Command:
    """Parse and validate one client frame; raise :class:`ProtocolError` naming what is wrong."""
    if len(raw) > _MAX_MESSAGE_CHARS:
        raise ProtocolError(RefusalCode.MALFORMED, f"message over {_MAX_MESSAGE_CHARS} characters")
    try:
        data = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(RefusalCode.MALFORMED, f"not JSON: {exc}") from None
    except RecursionError:  # sec (#9): ~1000 nested levels; not a ValueError
        raise ProtocolError(RefusalCode.MALFORMED, "JSON nested too deeply") from None
    if not isinstance(data, dict):
        raise ProtocolError(RefusalCode.MALFORMED, "a message must be a JSON object")
    raw_id = data.get("id")
    message_id = raw_id if isinstance(raw_id, str) and len(raw_id) <= 64 else None
    kind = data.get("type")
    if not isinstance(kind, str):
        raise ProtocolError(RefusalCode.MALFORMED, "a message needs a string 'type'",
                            message_id=message_id)
    if kind not in CLIENT_TYPES:
        raise ProtocolError(
            RefusalCode.UNKNOWN_TYPE,
            f"unknown message type {kind[:40]!r}; expected one of "
            + ", ".join(sorted(CLIENT_TYPES)),
            message_id=message_id,
        )
    try:
        message: Hello | Command = _CLIENT_ADAPTER.validate_json(raw)
    except ValidationError as exc:
        raise ProtocolError(RefusalCode.INVALID_VALUE, f"{kind}: {_describe(exc)}",
                            message_id=message_id, message_type=kind) from None
    return message


def parse_server_message(raw: str | bytes) -> Welcome | HelloRefused | LeaseState | Ack | \
        FootholdPreview | Telemetry | SimTruth | FootholdSuggestions | ClimbPlan:
    """Parse one server frame (for clients); raises ``pydantic.ValidationError`` if invalid."""
    result: (Welcome | HelloRefused | LeaseState | Ack | FootholdPreview | Telemetry | SimTruth
             | FootholdSuggestions | ClimbPlan) = _SERVER_ADAPTER.validate_json(raw)
    return result


# ------------------------------------------------------- api: the protocol described (issue 13)


def json_schemas() -> dict[str, dict[str, Any]]:
    """JSON Schema (2020-12) of the protocol, generated from the models: ``client`` for every
    message a client may send (:data:`ClientMessage`, as the server validates it) and
    ``server`` for every message the server sends (:data:`ServerMessage`, as it is encoded).
    Each message is one ``oneOf`` branch, told apart by its ``type`` constant."""
    return {"client": TypeAdapter(ClientMessage).json_schema(mode="validation"),
            "server": TypeAdapter(ServerMessage).json_schema(mode="serialization")}


def encode(message: BaseModel) -> str:
    """One message as the JSON text of a WebSocket frame."""
    return message.model_dump_json()
