"""How close each joint is to its servo's torque limit (the paper's overloads)."""

from __future__ import annotations

from collections.abc import Mapping

from robot._description import RobotDescription


def joint_torque_limits_nm(
    description: RobotDescription, *, safety_factor: float | None = None
) -> dict[str, float]:
    """Usable torque [N·m] per joint: stall torque after the reducer / safety factor.

    ``safety_factor`` defaults to the description's ``torque_safety_factor``; it must be >= 1.
    """
    factor = description.torque_safety_factor if safety_factor is None else safety_factor
    if not factor >= 1.0:
        raise ValueError(f"safety_factor must be >= 1, got {factor}")
    return {
        name: description.stall_torque_joint_nm(name) / factor for name in description.joint_names
    }


def joint_torque_margins(
    description: RobotDescription,
    joint_torques_nm: Mapping[str, float],
    *,
    safety_factor: float | None = None,
) -> dict[str, float]:
    """Per joint ``1 - |torque| / usable limit``: 1 unloaded, 0 at the limit, negative past it.

    Only the joints in ``joint_torques_nm`` are reported; an unknown name raises
    ``UnknownNameError`` listing the valid ones.
    """
    limits = joint_torque_limits_nm(description, safety_factor=safety_factor)
    margins = {}
    for name, torque in joint_torques_nm.items():
        description.joint(name)  # validates the name
        margins[name] = 1.0 - abs(float(torque)) / limits[name]
    return margins
