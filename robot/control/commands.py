"""The commands an operator (or a script) gives the robot, and the answer to each.

Commands are frozen dataclasses: they are values, checked in full by
:meth:`robot.control.RobotSystem.submit` before anything moves. Vectors are in the world frame W
(z up, metres, m/s). Every answer is a :class:`CommandResult`: accepted, or refused with one of
the machine-readable codes in :data:`REFUSAL_CODES` and a plain-English message saying why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np

LIMB_NAMES: Final[tuple[str, ...]] = ("limb_0", "limb_1", "limb_2", "limb_3")

JOG_EXPIRY_S: Final[float] = 0.5
"""A jog stops by itself this long [s] after its last renewal (lost link = stop)."""

RefusalCode = Literal[
    "ok",
    "bad_command",
    "unknown_limb",
    "unknown_joint",
    "unreachable",
    "joint_limit",
    "torque_limit",
    "stability",
    "too_few_grips",
    "limb_not_selected",
    "limb_gripping",
    "limb_not_gripping",
    "too_fast",
    "busy",
    "fault",
    "not_confirmed",
    "torque_off",
    "not_running",
    # checks against the terrain the robot knows, the release override and torque off (safety)
    "inside_terrain",
    "off_scan",
    "terrain_clearance",
    "hanging",
]

REFUSAL_CODES: Final[frozenset[str]] = frozenset(RefusalCode.__args__)  # type: ignore[attr-defined]
"""Every code a :class:`CommandResult` can carry (``"ok"`` for accepted commands)."""


def _vector3(value: object, name: str) -> tuple[float, float, float]:
    """A finite 3-vector as a tuple of floats; ``ValueError`` naming the argument otherwise."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 3-vector of numbers, got {value!r}") from exc
    if array.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return (float(array[0]), float(array[1]), float(array[2]))


def _limb_name(limb: object) -> str:
    if limb not in LIMB_NAMES:
        raise ValueError(f"unknown limb {limb!r}; valid limbs: {', '.join(LIMB_NAMES)}")
    return str(limb)


@dataclass(frozen=True)
class SelectSwingLimb:
    """Choose the limb the next swing, jog, release and grip commands act on."""

    limb: str

    def __post_init__(self) -> None:
        _limb_name(self.limb)


@dataclass(frozen=True)
class SetFoothold:
    """Swing the selected (released) limb to a foothold: lift, transfer, descend, align the palm.

    ``point_world`` [m] is the foothold on the terrain, ``normal_world`` its outward surface
    normal (normalised here); both in W.
    """

    limb: str
    point_world: tuple[float, float, float]
    normal_world: tuple[float, float, float]

    def __post_init__(self) -> None:
        _limb_name(self.limb)
        object.__setattr__(self, "point_world", _vector3(self.point_world, "point_world"))
        normal = np.asarray(_vector3(self.normal_world, "normal_world"))
        length = float(np.linalg.norm(normal))
        if length < 1e-9:
            raise ValueError("normal_world must not be the zero vector")
        object.__setattr__(self, "normal_world", _vector3(normal / length, "normal_world"))


@dataclass(frozen=True)
class JogLimb:
    """Move the selected (released) foot at ``velocity_world`` [m/s, W].

    The jog expires :data:`JOG_EXPIRY_S` after the last ``JogLimb`` for that limb; sending it
    again renews it (and may change the velocity). A zero velocity holds the foot.
    """

    limb: str
    velocity_world: tuple[float, float, float]

    def __post_init__(self) -> None:
        _limb_name(self.limb)
        object.__setattr__(self, "velocity_world", _vector3(self.velocity_world, "velocity_world"))


@dataclass(frozen=True)
class MoveBase:
    """Move the base by ``displacement_world`` [m, W] with all four grippers engaged.

    The stance feet stay fixed on the rock: each moves in the base frame by the opposite
    displacement. ``duration_s`` (optional, [s]) stretches the motion beyond the fastest one
    the joint limits allow.
    """

    displacement_world: tuple[float, float, float]
    duration_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "displacement_world", _vector3(self.displacement_world, "displacement_world")
        )
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise ValueError(f"duration_s must be a positive number, got {self.duration_s!r}")


@dataclass(frozen=True)
class Grip:
    """Close the limb's gripper until it is closed or its current reaches the grip threshold."""

    limb: str

    def __post_init__(self) -> None:
        _limb_name(self.limb)


@dataclass(frozen=True)
class Release:
    """Open the limb's gripper.

    Refused unless the remaining grips keep the robot statically stable with margin, and
    never with fewer than three remaining grips unless ``override`` is true (the stability
    check still applies then: the override never lets go below what keeps the robot up).
    """

    limb: str
    override: bool = False

    def __post_init__(self) -> None:
        _limb_name(self.limb)
        _strict_bool(self.override, "override")


@dataclass(frozen=True)
class Stop:
    """Freeze and hold: motion stops, grippers stay closed, torque stays on."""


def _strict_bool(value: object, name: str) -> None:
    """A flag must be exactly ``True`` or ``False``: ``1`` or ``"yes"`` is a typo, not a yes."""
    if type(value) is not bool:
        raise ValueError(f"{name} must be true or false, got {value!r}")


@dataclass(frozen=True)
class TorqueOff:
    """Cut torque on every servo. Deliberate: refused unless ``confirm`` is true.

    While the robot hangs on the wall (a grip holds and its limb carries load) the limbs would
    sag and the grips be wrenched: refused unless ``held_by_person`` says, explicitly, that a
    person holds the robot. Both flags must be real booleans (``1`` is refused).
    """

    confirm: bool = False
    held_by_person: bool = False

    def __post_init__(self) -> None:
        _strict_bool(self.confirm, "confirm")
        _strict_bool(self.held_by_person, "held_by_person")


@dataclass(frozen=True)
class TorqueOn:
    """Bring torque back on every servo, holding the present positions."""


@dataclass(frozen=True)
class RebootJoint:
    """Reboot one faulted servo (joint or gripper name) and restore it.

    Refused unless the other limbs carry the load: they all grip and stay stable without it.
    """

    joint: str

    def __post_init__(self) -> None:
        if not isinstance(self.joint, str) or not self.joint.startswith("limb_"):
            raise ValueError(f"joint must be a joint name like 'limb_0_pitch1', got {self.joint!r}")


@dataclass(frozen=True)
class PullTest:
    """Load ``limb``'s closed grip step by step and watch its foot and joint loads.

    Only a passed pull test makes a grip ``verified``; one runs by itself after every grip.
    """

    limb: str

    def __post_init__(self) -> None:
        _limb_name(self.limb)


Command = (
    SelectSwingLimb
    | SetFoothold
    | JogLimb
    | MoveBase
    | Grip
    | Release
    | Stop
    | TorqueOff
    | TorqueOn
    | RebootJoint
    | PullTest
)
"""Any command :meth:`robot.control.RobotSystem.submit` accepts."""


@dataclass(frozen=True)
class CommandResult:
    """The answer to a submitted command.

    ``code`` is ``"ok"`` when accepted, else one of :data:`REFUSAL_CODES`; ``message`` says in
    plain English what was done or why not.
    """

    accepted: bool
    code: str
    message: str = field(default="")

    def __post_init__(self) -> None:
        if self.code not in REFUSAL_CODES:
            raise ValueError(f"unknown result code {self.code!r}; valid: {sorted(REFUSAL_CODES)}")
        if self.accepted != (self.code == "ok"):
            raise ValueError("an accepted result has code 'ok', a refusal any other code")

    @staticmethod
    def ok(message: str = "accepted") -> CommandResult:
        """An accepted command."""
        return CommandResult(True, "ok", message)

    @staticmethod
    def refuse(code: str, message: str) -> CommandResult:
        """A refused command with its reason."""
        return CommandResult(False, code, message)
