"""The one robot description: geometry, limits, servos, grippers, bus and masses, from TOML.

Everything downstream (kinematics, statics, URDF, the bus's motor dict, the simulated world) reads
its numbers from a :class:`RobotDescription`, so a real robot's values replace the defaults in
``configs/robot/limbero.toml`` and nowhere else. The models validate at construction and raise
:class:`robot.errors.ConfigError` whose message lists the valid choices.
"""

from __future__ import annotations

import logging
import math
import tomllib
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from robot.bus._motor import MotorSpec
from robot.errors import ConfigError, UnknownNameError

logger = logging.getLogger(__name__)

DEFAULT_DESCRIPTION_PATH = (
    Path(__file__).resolve().parents[1] / "configs" / "robot" / "limbero.toml"
)

LIMB_NAMES: tuple[str, ...] = ("limb_0", "limb_1", "limb_2", "limb_3")
"""Contract names: 0 front-left, 1 rear-left, 2 rear-right, 3 front-right."""
JOINT_SUFFIXES: tuple[str, ...] = ("yaw", "pitch1", "pitch2", "wrist")
"""Joint order within a limb, also the order of every per-limb ``q`` vector."""
VALID_BAUDRATES: tuple[int, ...] = (
    9600,
    57600,
    115200,
    1000000,
    2000000,
    3000000,
    4000000,
    4500000,
)
OperatingMode = Literal["position", "extended_position", "current_based_position"]


def contract_joint_id(limb_index: int, joint_index: int) -> int:
    """Dynamixel ID of joint ``joint_index`` (0 yaw .. 3 wrist, 4 gripper): 10(i+1)+k+1."""
    return 10 * (limb_index + 1) + joint_index + 1


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ServoModel(_Frozen):
    """Data-sheet figures of one Dynamixel model at 12 V."""

    model_number: int
    stall_torque_nm: float = Field(gt=0)
    stall_current_a: float = Field(gt=0)
    no_load_speed_rpm: float = Field(gt=0)
    standby_current_a: float = Field(default=0.04, ge=0)
    """Supply current of the servo's electronics with nothing to drive [A] (data sheet)."""
    nominal_voltage_v: float = Field(default=12.0, gt=0)
    """The supply the stall figures are given at [V]."""

    @property
    def winding_resistance_ohm(self) -> float:
        """Motor resistance [Ω] from the stall line: at stall the supply drives only it."""
        return self.nominal_voltage_v / self.stall_current_a

    @property
    def torque_per_amp_nm(self) -> float:
        """Horn torque per ampere [N·m/A], the linear stall line the emulator uses for currents."""
        return self.stall_torque_nm / self.stall_current_a


class BaseDescription(_Frozen):
    """The central body: a box in the base frame B."""

    size_m: tuple[float, float, float]
    mass_kg: float = Field(gt=0)
    com_in_base_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _positive_size(self) -> BaseDescription:
        if min(self.size_m) <= 0:
            raise ValueError(f"base.size_m must be positive, got {self.size_m}")
        return self


class BusSettings(_Frozen):
    """How to open the chain: port, baudrate and the latency settings that make a cycle fast."""

    port: str
    baudrate: int
    latency_timer_ms: int = Field(ge=0, le=16)
    return_delay_us: int = Field(ge=0, le=508)
    watchdog_ms: int = Field(ge=0, le=127 * 20)

    @model_validator(mode="after")
    def _check(self) -> BusSettings:
        if self.baudrate not in VALID_BAUDRATES:
            raise ValueError(f"bus.baudrate {self.baudrate} is not one of {list(VALID_BAUDRATES)}")
        if self.watchdog_ms % 20:
            raise ValueError(f"bus.watchdog_ms must be a multiple of 20 ms, got {self.watchdog_ms}")
        if self.return_delay_us % 2:
            raise ValueError(
                f"bus.return_delay_us must be even (2 us units), got {self.return_delay_us}"
            )
        return self


class LimbGeometry(_Frozen):
    """Link lengths [m] of one limb (all limbs share the design)."""

    yaw_to_pitch1_m: float = Field(ge=0)
    thigh_m: float = Field(gt=0)
    shank_m: float = Field(gt=0)
    wrist_to_palm_m: float = Field(gt=0)
    gripper_radius_m: float = Field(gt=0)


class LimbMasses(_Frozen):
    """Lumped masses [kg] of one limb; the gripper is included."""

    shoulder_kg: float = Field(ge=0)
    thigh_kg: float = Field(ge=0)
    shank_kg: float = Field(ge=0)
    wrist_kg: float = Field(ge=0)
    gripper_kg: float = Field(ge=0)

    @property
    def total_kg(self) -> float:
        """Mass of the whole limb [kg]."""
        return self.shoulder_kg + self.thigh_kg + self.shank_kg + self.wrist_kg + self.gripper_kg


class NominalStance(_Frozen):
    """Joint angles [rad] of the stance the robot is placed in (also the homing pose)."""

    yaw_rad: float
    pitch1_rad: float
    pitch2_rad: float
    wrist_rad: float

    def as_array(self) -> np.ndarray:
        """``(4,)`` joint angles [rad] in the order yaw, pitch1, pitch2, wrist."""
        return np.array([self.yaw_rad, self.pitch1_rad, self.pitch2_rad, self.wrist_rad])


class GripperSettings(_Frozen):
    """The worm-geared spine gripper and what it can hold.

    The servo horn turns a ≈25:1 self-locking worm; closure is measured along the horn travel from
    ``open_horn_rad`` (0) to ``closed_horn_rad`` (1).
    """

    model: str
    worm_reduction: float = Field(gt=0)
    worm_efficiency: float = Field(gt=0, le=1)
    sign: Literal[1, -1] = 1
    closed_horn_rad: float
    open_horn_rad: float
    grip_closed_fraction: float = Field(gt=0, lt=1)
    contact_tolerance_m: float = Field(gt=0)
    grasp_search_radius_m: float = Field(gt=0)
    holding_force_n: float = Field(gt=0)
    holding_moment_nm: float = Field(gt=0)

    @model_validator(mode="after")
    def _travel(self) -> GripperSettings:
        if self.closed_horn_rad == self.open_horn_rad:
            raise ValueError("gripper.open_horn_rad and closed_horn_rad must differ")
        return self

    @property
    def open_joint_rad(self) -> float:
        """Open position as the bus reports it: worm-wheel angle [rad] = horn / reduction."""
        return self.sign * self.open_horn_rad / self.worm_reduction

    @property
    def closed_joint_rad(self) -> float:
        """Closed position as the bus reports it: worm-wheel angle [rad] = horn / reduction."""
        return self.sign * self.closed_horn_rad / self.worm_reduction

    def closure_fraction(self, horn_rad: float) -> float:
        """Closure in [0, 1] (0 open, 1 closed) of a horn angle [rad], clipped to the travel."""
        span = self.closed_horn_rad - self.open_horn_rad
        return min(1.0, max(0.0, (horn_rad - self.open_horn_rad) / span))

    def horn_for_closure(self, fraction: float) -> float:
        """Horn angle [rad] for a closure in [0, 1]; raises ``ConfigError`` outside."""
        if not 0.0 <= fraction <= 1.0:
            raise ConfigError(f"closure fraction must be in [0, 1], got {fraction}")
        return self.open_horn_rad + fraction * (self.closed_horn_rad - self.open_horn_rad)


class JointDescription(_Frozen):
    """One actuated joint: its servo, ID, mounting and limits."""

    name: str
    model: str
    id: int = Field(ge=0, le=252)
    reduction: float = Field(gt=0)
    efficiency: float = Field(gt=0, le=1)
    sign: Literal[1, -1] = 1
    homing_offset_rad: float = 0.0
    lower_rad: float
    upper_rad: float
    operating_mode: OperatingMode = "position"

    @model_validator(mode="after")
    def _limits(self) -> JointDescription:
        if not self.lower_rad < self.upper_rad:
            raise ValueError(
                f"{self.name}: lower_rad {self.lower_rad} must be below upper_rad {self.upper_rad}"
            )
        if self.operating_mode == "position":
            # a single-turn servo covers horn [-pi, pi) around tick 2048
            reach = math.pi / self.reduction
            lo, hi = self.homing_offset_rad - reach, self.homing_offset_rad + reach
            if self.lower_rad < lo or self.upper_rad > hi:
                raise ValueError(
                    f"{self.name}: limits [{self.lower_rad}, {self.upper_rad}] rad exceed the "
                    f"single-turn range [{lo:.3f}, {hi:.3f}] rad of position mode; "
                    "use operating_mode 'extended_position'"
                )
        return self

    def motor_spec(self) -> MotorSpec:
        """The bus's :class:`MotorSpec` for this joint."""
        return MotorSpec(
            id=self.id,
            model=self.model,
            reduction=self.reduction,
            sign=self.sign,
            homing_offset_rad=self.homing_offset_rad,
            efficiency=self.efficiency,
        )

    def within_limits(self, q_rad: float, tol_rad: float = 1e-9) -> bool:
        """True if ``q_rad`` lies inside [lower_rad, upper_rad] (with a tiny tolerance)."""
        return self.lower_rad - tol_rad <= q_rad <= self.upper_rad + tol_rad


class LimbDescription(_Frozen):
    """One limb: mount pose in B, link lengths, masses, its four joints and its gripper."""

    name: str
    mount_xyz_in_base_m: tuple[float, float, float]
    mount_yaw_deg: float
    gripper_id: int = Field(ge=0, le=252)
    joints: tuple[JointDescription, ...]
    geometry: LimbGeometry
    masses: LimbMasses
    gripper: GripperSettings
    nominal_stance: NominalStance

    @model_validator(mode="after")
    def _names(self) -> LimbDescription:
        if self.name not in LIMB_NAMES:
            raise ValueError(f"limb name {self.name!r} is not one of {list(LIMB_NAMES)}")
        expected = [f"{self.name}_{s}" for s in JOINT_SUFFIXES]
        got = [j.name for j in self.joints]
        if got != expected:
            raise ValueError(f"{self.name}: joints must be exactly {expected} in order, got {got}")
        for k, joint in enumerate(self.joints):
            want = contract_joint_id(self.index, k)
            if joint.id != want:
                raise ValueError(
                    f"{joint.name}: id must be {want} (10(i+1)+{k + 1}), got {joint.id}"
                )
        want_gripper = contract_joint_id(self.index, 4)
        if self.gripper_id != want_gripper:
            raise ValueError(
                f"{self.gripper_name}: id must be {want_gripper}, got {self.gripper_id}"
            )
        return self

    @property
    def index(self) -> int:
        """Limb number 0..3."""
        return int(self.name.rsplit("_", 1)[1])

    @property
    def gripper_name(self) -> str:
        """Contract name of the gripper servo, ``limb_<i>_gripper``."""
        return f"{self.name}_gripper"

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The four joint names in q order (yaw, pitch1, pitch2, wrist)."""
        return tuple(j.name for j in self.joints)

    @cached_property
    def mount_yaw_rad(self) -> float:
        """Mount yaw [rad] about B's z."""
        return math.radians(self.mount_yaw_deg)

    @cached_property
    def lower_rad(self) -> np.ndarray:
        """``(4,)`` lower joint limits [rad]."""
        return np.array([j.lower_rad for j in self.joints])

    @cached_property
    def upper_rad(self) -> np.ndarray:
        """``(4,)`` upper joint limits [rad]."""
        return np.array([j.upper_rad for j in self.joints])

    def gripper_motor_spec(self) -> MotorSpec:
        """The bus's :class:`MotorSpec` for the gripper servo ("joint" = worm-wheel angle)."""
        return MotorSpec(
            id=self.gripper_id,
            model=self.gripper.model,
            reduction=self.gripper.worm_reduction,
            sign=self.gripper.sign,
            homing_offset_rad=0.0,
            efficiency=self.gripper.worm_efficiency,
        )


class RobotDescription(_Frozen):
    """The whole robot. Build with :func:`load_robot_description`."""

    name: str
    torque_safety_factor: float = Field(ge=1.0)
    base: BaseDescription
    bus: BusSettings
    servo_models: dict[str, ServoModel]
    limb_geometry: LimbGeometry
    limb_masses: LimbMasses
    nominal_stance: NominalStance
    gripper: GripperSettings
    limbs: tuple[LimbDescription, ...]

    @model_validator(mode="before")
    @classmethod
    def _share_limb_design(cls, data: Any) -> Any:
        """Give each limb the shared geometry/masses/gripper/stance unless it overrides them."""
        if not isinstance(data, dict):
            return data
        shared = {
            "geometry": data.get("limb_geometry"),
            "masses": data.get("limb_masses"),
            "gripper": data.get("gripper"),
            "nominal_stance": data.get("nominal_stance"),
        }
        limbs = data.get("limbs")
        if isinstance(limbs, list | tuple):
            filled = []
            defaults = {k: v for k, v in shared.items() if v is not None}
            for limb in limbs:
                filled.append({**defaults, **limb} if isinstance(limb, dict) else limb)
            data = {**data, "limbs": filled}
        return data

    @model_validator(mode="after")
    def _check(self) -> RobotDescription:
        names = [limb.name for limb in self.limbs]
        if names != list(LIMB_NAMES):
            raise ValueError(f"limbs must be exactly {list(LIMB_NAMES)} in order, got {names}")
        models = sorted(self.servo_models)
        for name, spec in self.motor_specs().items():
            if spec.model not in self.servo_models:
                raise ValueError(f"{name}: servo model {spec.model!r} is not one of {models}")
        return self

    # ---- look-ups -------------------------------------------------------------------------
    def limb(self, limb: str | int) -> LimbDescription:
        """A limb by name (``"limb_2"``) or index (2)."""
        name = limb if isinstance(limb, str) else f"limb_{limb}"
        for candidate in self.limbs:
            if candidate.name == name:
                return candidate
        raise UnknownNameError(f"unknown limb {limb!r}; valid: {list(LIMB_NAMES)}")

    @cached_property
    def _joints_by_name(self) -> dict[str, JointDescription]:
        return {j.name: j for limb in self.limbs for j in limb.joints}

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All 16 joint names, limb by limb, in q order."""
        return tuple(self._joints_by_name)

    def joint(self, name: str) -> JointDescription:
        """A joint by its contract name."""
        try:
            return self._joints_by_name[name]
        except KeyError:
            raise UnknownNameError(
                f"unknown joint {name!r}; valid: {list(self._joints_by_name)}"
            ) from None

    def joint_limits(self) -> dict[str, tuple[float, float]]:
        """``{joint name: (lower_rad, upper_rad)}`` for the 16 joints."""
        return {n: (j.lower_rad, j.upper_rad) for n, j in self._joints_by_name.items()}

    def servo_model(self, model: str) -> ServoModel:
        """Data-sheet figures of a servo model."""
        try:
            return self.servo_models[model]
        except KeyError:
            raise UnknownNameError(
                f"unknown servo model {model!r}; valid: {sorted(self.servo_models)}"
            ) from None

    def motor_specs(self) -> dict[str, MotorSpec]:
        """The bus's motor dict: 16 joints and 4 grippers by contract name (20 servos)."""
        specs: dict[str, MotorSpec] = {}
        for limb in self.limbs:
            for joint in limb.joints:
                specs[joint.name] = joint.motor_spec()
            specs[limb.gripper_name] = limb.gripper_motor_spec()
        return specs

    def stall_torque_joint_nm(self, joint_name: str) -> float:
        """Stall torque at the joint [N·m]: servo stall x reduction x reducer efficiency."""
        joint = self.joint(joint_name)
        return self.servo_model(joint.model).stall_torque_nm * joint.reduction * joint.efficiency

    @property
    def total_mass_kg(self) -> float:
        """Base plus four limbs [kg]."""
        return self.base.mass_kg + sum(limb.masses.total_kg for limb in self.limbs)


def _summarise(error: ValidationError) -> str:
    lines = []
    for item in error.errors():
        where = ".".join(str(p) for p in item["loc"]) or "(top level)"
        lines.append(f"  {where}: {item['msg']}")
    return "\n".join(lines)


def robot_description_from_dict(
    data: dict[str, Any], *, source: str = "<dict>"
) -> RobotDescription:
    """Validate a description given as a dict (the parsed TOML); raise ``ConfigError`` on errors."""
    try:
        return RobotDescription.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"invalid robot description {source}:\n{_summarise(exc)}") from exc


def load_robot_description(path: str | Path | None = None) -> RobotDescription:
    """Load and validate a robot description (default ``configs/robot/limbero.toml``).

    Raises ``ConfigError`` naming the file when it is missing, not TOML, or invalid.
    """
    file = Path(path) if path is not None else DEFAULT_DESCRIPTION_PATH
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read robot description {file}: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"robot description {file} is not valid TOML: {exc}") from exc
    description = robot_description_from_dict(data, source=str(file))
    logger.debug("loaded robot description %s from %s", description.name, file)
    return description
