"""The seam between the emulated servo chain and the simulated world behind it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable


class LoadModel(Protocol):
    """What the servos feel: the emulator asks it once per physics tick.

    The emulator owns the servos (goal following, torque enable, limits, faults); the load model
    owns the robot and the wall (which feet grip, where the base is, what gravity loads each joint).
    """

    def horn_torques(
        self,
        horn_positions_rad: Mapping[int, float],
        torque_enabled: Mapping[int, bool],
        dt_s: float,
    ) -> dict[int, float]:
        """External load torque [N·m] at each servo's horn, by Dynamixel ID.

        ``horn_positions_rad`` is each servo's present horn angle [rad, 0 at tick 2048]; IDs absent
        from the result carry no load. ``dt_s`` is the time since the previous call [s].
        """
        ...


@runtime_checkable
class CompliantLoadModel(Protocol):
    """A load model that treats the servos as springs (``robot.sim.ClimbingModel``).

    The emulator passes each servo's horn stiffness (from its Position P Gain; 0 with torque
    off) and the motors' positions, and reads back where the horns really are, so Present
    Position shows the deflection under load.
    """

    def horn_torques(
        self,
        horn_positions_rad: Mapping[int, float],
        torque_enabled: Mapping[int, bool],
        dt_s: float,
        *,
        stiffness_nm_per_rad: Mapping[int, float] | None = None,
    ) -> dict[int, float]:
        """:meth:`LoadModel.horn_torques`; ``horn_positions_rad`` are the motors' positions."""
        ...

    def present_horn_positions_rad(self) -> Mapping[int, float]:
        """Each listed servo's true horn angle [rad]: motor position plus deflection."""
        ...
