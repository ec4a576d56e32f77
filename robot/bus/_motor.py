"""One motor on the bus, and the conversion between its horn and the joint it drives.

The bus is the only place where ticks exist; past it everything is SI. The conversion from
the servo horn (the motor's output shaft, in rad from its centre tick 2048) to the joint goes
through the reducer and the mounting, and is needed by both the bus and the simulated robot,
so it lives here once.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MotorSpec:
    """A servo on the chain and how its horn maps to its joint.

    Attributes
    ----------
    id : Dynamixel ID (1..252).
    model : model name, a key of the control-table registry (e.g. ``"XM540-W270"``).
    reduction : horn turns per joint turn (3.5 for the pitch joints' planetary reducers).
    sign : +1 or -1, the horn direction that turns the joint positive.
    homing_offset_rad : joint angle [rad] when the horn is at its centre (tick 2048).
    efficiency : reducer efficiency in (0, 1]; joint torque = horn torque * reduction * efficiency.
    """

    id: int
    model: str
    reduction: float = 1.0
    sign: int = 1
    homing_offset_rad: float = 0.0
    efficiency: float = 1.0

    def __post_init__(self) -> None:
        if not 0 <= self.id <= 252:
            raise ValueError(f"Dynamixel id must be in 0..252, got {self.id}")
        if self.reduction <= 0:
            raise ValueError(f"reduction must be > 0, got {self.reduction}")
        if self.sign not in (1, -1):
            raise ValueError(f"sign must be +1 or -1, got {self.sign}")
        if not 0 < self.efficiency <= 1:
            raise ValueError(f"efficiency must be in (0, 1], got {self.efficiency}")

    def horn_to_joint(self, horn_rad: float) -> float:
        """Joint angle [rad] from the horn angle [rad, 0 at tick 2048]."""
        return self.sign * horn_rad / self.reduction + self.homing_offset_rad

    def joint_to_horn(self, joint_rad: float) -> float:
        """Horn angle [rad, 0 at tick 2048] that puts the joint at ``joint_rad``."""
        return self.sign * (joint_rad - self.homing_offset_rad) * self.reduction

    def horn_velocity_to_joint(self, horn_rad_s: float) -> float:
        """Joint velocity [rad/s] from the horn velocity [rad/s]."""
        return self.sign * horn_rad_s / self.reduction

    def joint_velocity_to_horn(self, joint_rad_s: float) -> float:
        """Horn velocity [rad/s] for a joint velocity [rad/s]."""
        return self.sign * joint_rad_s * self.reduction

    def horn_torque_to_joint(self, horn_nm: float) -> float:
        """Joint torque [N·m] delivered by a horn torque [N·m]."""
        return self.sign * horn_nm * self.reduction * self.efficiency

    def joint_torque_to_horn(self, joint_nm: float) -> float:
        """Horn torque [N·m] needed to hold a joint torque [N·m]."""
        return self.sign * joint_nm / (self.reduction * self.efficiency)
