"""The safety rules, as pure functions: every command is checked here before anything moves.

Each check takes plain numbers (already-predicted joint angles, torques, stability margins,
who grips) and returns a :class:`~robot.control.commands.CommandResult`: accepted, or refused
with a code and a message that says why. Nothing here talks to the bus or keeps state, so each
rule is tested on its own.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot.control.commands import LIMB_NAMES, CommandResult

OK = CommandResult.ok()


@dataclass(frozen=True)
class SafetyLimits:
    """The margins the rules keep.

    Attributes
    ----------
    torque_safety_factor : a predicted joint torque times this must stay under the joint's
        torque limit (the description's ``torque_safety_factor``; 1.5 keeps a third in reserve).
    min_stability_margin_m : smallest tumble stability margin [m] a stance may have.
    min_grips : grips that must remain after a release unless the operator overrides.
    max_jog_speed_m_s : fastest allowed foot jog [m/s].
    joint_limit_margin_rad : distance [rad] kept from each joint's position limits.
    """

    torque_safety_factor: float = 1.5
    min_stability_margin_m: float = 0.02
    min_grips: int = 3
    max_jog_speed_m_s: float = 0.05
    joint_limit_margin_rad: float = 0.01

    def __post_init__(self) -> None:
        if not self.torque_safety_factor >= 1.0:
            raise ValueError(f"torque_safety_factor must be >= 1, got {self.torque_safety_factor}")
        if self.min_stability_margin_m < 0:
            raise ValueError("min_stability_margin_m must be >= 0")
        if self.min_grips < 1:
            raise ValueError("min_grips must be >= 1")
        if self.max_jog_speed_m_s <= 0:
            raise ValueError("max_jog_speed_m_s must be > 0")
        if self.joint_limit_margin_rad < 0:
            raise ValueError("joint_limit_margin_rad must be >= 0")


def limb_of(joint: str) -> str:
    """The limb a joint or gripper belongs to (``"limb_2_pitch1"`` → ``"limb_2"``)."""
    limb = "_".join(joint.split("_")[:2])
    if limb not in LIMB_NAMES:
        raise ValueError(f"{joint!r} is not a limb joint; limbs are {', '.join(LIMB_NAMES)}")
    return limb


def check_limb(limb: str) -> CommandResult:
    """Refuse names that are not one of the four limbs."""
    if limb not in LIMB_NAMES:
        return CommandResult.refuse(
            "unknown_limb", f"unknown limb {limb!r}; valid limbs: {', '.join(LIMB_NAMES)}"
        )
    return OK


def check_reach(
    limb: str,
    solve: Callable[[], NDArray[np.float64]],
    unreachable: type[Exception] | tuple[type[Exception], ...],
    what: str = "the target",
) -> tuple[CommandResult, NDArray[np.float64] | None]:
    """Run an IK ``solve`` for ``limb``; refuse with ``unreachable`` if it raises that error."""
    try:
        q = solve()
    except unreachable as exc:
        return CommandResult.refuse("unreachable", f"{limb} cannot reach {what}: {exc}"), None
    if not np.all(np.isfinite(q)):
        return CommandResult.refuse("unreachable", f"{limb} cannot reach {what}: no solution"), None
    return OK, q


def check_joint_limits(
    positions_rad: Mapping[str, float],
    limits_rad: Mapping[str, tuple[float, float]],
    margin_rad: float = 0.0,
) -> CommandResult:
    """Refuse if any joint position [rad] lies outside its ``(lower, upper)`` limits less margin."""
    for joint, q in positions_rad.items():
        lower, upper = limits_rad[joint]
        if not math.isfinite(q) or q < lower + margin_rad or q > upper - margin_rad:
            return CommandResult.refuse(
                "joint_limit",
                f"{joint} would reach {math.degrees(q):.1f}°, outside its limits "
                f"[{math.degrees(lower):.1f}°, {math.degrees(upper):.1f}°]",
            )
    return OK


def torque_margins_nm(
    torques_nm: Mapping[str, float], limits_nm: Mapping[str, float]
) -> dict[str, float]:
    """Per joint, the torque [N·m] left before its limit: ``τ_max - |τ|`` (negative = over)."""
    return {joint: limits_nm[joint] - abs(tau) for joint, tau in torques_nm.items()}


def check_torques(
    torques_nm: Mapping[str, float],
    limits_nm: Mapping[str, float],
    safety_factor: float,
    situation: str = "",
) -> CommandResult:
    """Refuse if a predicted joint torque [N·m] times ``safety_factor`` exceeds its limit [N·m]."""
    worst_joint, worst_ratio = None, 0.0
    for joint, tau in torques_nm.items():
        ratio = abs(tau) / limits_nm[joint]
        if not math.isfinite(ratio):
            ratio = math.inf
        if ratio > worst_ratio:
            worst_joint, worst_ratio = joint, ratio
    if worst_joint is not None and worst_ratio * safety_factor > 1.0:
        where = f" {situation}" if situation else ""
        return CommandResult.refuse(
            "torque_limit",
            f"{worst_joint} would need {abs(torques_nm[worst_joint]):.2f} N·m{where}, "
            f"{100 * worst_ratio:.0f}% of its {limits_nm[worst_joint]:.2f} N·m limit "
            f"(at most {100 / safety_factor:.0f}% allowed)",
        )
    return OK


def check_stability(margin_m: float, min_margin_m: float, situation: str) -> CommandResult:
    """Refuse if a stance's tumble stability margin [m] is below ``min_margin_m``."""
    if not math.isfinite(margin_m) or margin_m < min_margin_m:
        shown = f"{100 * margin_m:.1f} cm" if math.isfinite(margin_m) else "undefined"
        return CommandResult.refuse(
            "stability",
            f"{situation}: stability margin {shown} is below the "
            f"{100 * min_margin_m:.1f} cm required",
        )
    return OK


def check_release(
    limb: str,
    gripping: Collection[str],
    margin_without_m: float,
    limits: SafetyLimits,
    *,
    override: bool = False,
) -> CommandResult:
    """The release rule: the remaining grips must hold the robot.

    Refused when ``limb`` is not gripping, when no grip would remain (always), when fewer than
    ``limits.min_grips`` would remain (unless ``override``), and when the stance left behind
    would be less stable than ``limits.min_stability_margin_m`` (``margin_without_m`` [m]).
    The override never skips the stability check: below three grips ``margin_without_m`` is
    the margin of the line (or point) of the grips that remain (``robot/control/_support.py``),
    so the override lets go only where the remaining grips still keep the robot on the wall.
    """
    if limb not in gripping:
        return CommandResult.refuse(
            "limb_not_gripping", f"{limb} is not gripping; nothing to release"
        )
    remaining = sorted(set(gripping) - {limb})
    if not remaining:
        return CommandResult.refuse(
            "too_few_grips", f"releasing {limb} would leave the robot with no grip at all"
        )
    if len(remaining) < limits.min_grips:
        if not override:
            return CommandResult.refuse(
                "too_few_grips",
                f"releasing {limb} would leave {len(remaining)} grip(s) "
                f"({', '.join(remaining)}); at least {limits.min_grips} are required "
                "unless you override",
            )
        held = check_stability(
            margin_without_m, limits.min_stability_margin_m,
            f"even with the override, {len(remaining)} grip(s) ({', '.join(remaining)}) would "
            "not keep the robot on the wall without " + limb,
        )
        if not held.accepted:
            return held
        return CommandResult.ok(
            f"release {limb} overridden: {len(remaining)} grip(s) remain ({', '.join(remaining)}), "
            f"stability margin {100 * margin_without_m:.1f} cm"
        )
    stable = check_stability(
        margin_without_m, limits.min_stability_margin_m, f"without {limb}'s grip"
    )
    if not stable.accepted:
        return stable
    return CommandResult.ok(f"release {limb}: {', '.join(remaining)} keep the robot stable")


def check_no_faults(faulted: Mapping[str, Iterable[str]]) -> CommandResult:
    """Refuse motion while any servo is faulted (a fault stops all motion until recovered)."""
    if faulted:
        parts = [
            f"{joint} ({', '.join(flags) or 'fault'})" for joint, flags in sorted(faulted.items())
        ]
        return CommandResult.refuse(
            "fault", f"fault on {'; '.join(parts)}: motion is stopped until it is recovered"
        )
    return OK


def check_foothold_surface(
    limb: str, depth_m: float | None, tolerance_m: float, *, scanned: bool
) -> CommandResult:
    """Refuse a foothold inside the rock or off the scan.

    ``depth_m`` [m] is how far the foothold lies below the known surface under it (negative
    above it), None where the robot knows no surface (off the scanned map); ``tolerance_m``
    [m] is how deep a palm may press. ``scanned`` says whether a map was given (else the wall
    plane is the only surface known).
    """
    if depth_m is None:
        return CommandResult.refuse(
            "off_scan",
            f"{limb}'s foothold is off the scanned terrain: the robot does not know where the "
            "rock is there; choose a point on the map (or scan that part of the wall)",
        )
    if not math.isfinite(depth_m) or depth_m > tolerance_m:
        surface = "scanned rock surface" if scanned else "wall"
        return CommandResult.refuse(
            "inside_terrain",
            f"{limb}'s foothold is {100 * depth_m:.1f} cm inside the rock (below the {surface} "
            f"under it; at most {100 * tolerance_m:.1f} cm allowed): pick a point on the surface",
        )
    return OK


def check_base_clearance(
    clearance_m: float, start_clearance_m: float, required_m: float, distance_m: float
) -> CommandResult:
    """Refuse a base move that brings the body into (or too close to) the rock.

    ``clearance_m`` [m] is the smallest gap between the base and the rock along the whole move,
    ``start_clearance_m`` the gap now. A move must keep ``required_m``, or, when the body is
    already closer than that, never come closer than it is (so it can always back away).
    """
    floor = min(required_m, start_clearance_m)
    if not math.isfinite(clearance_m) or clearance_m < floor - 1e-6:
        where = ("into the rock" if clearance_m < 0
                 else f"within {100 * clearance_m:.1f} cm of the rock")
        return CommandResult.refuse(
            "terrain_clearance",
            f"moving the base by {100 * distance_m:.1f} cm would bring the body {where} "
            f"({100 * required_m:.1f} cm clearance required, "
            f"{100 * start_clearance_m:.1f} cm now): move it away from the wall instead",
        )
    return OK


def check_jog_speed(speed_m_s: float, limits: SafetyLimits) -> CommandResult:
    """Refuse a jog faster than ``limits.max_jog_speed_m_s``."""
    if speed_m_s > limits.max_jog_speed_m_s:
        return CommandResult.refuse(
            "too_fast",
            f"jog speed {100 * speed_m_s:.1f} cm/s exceeds the "
            f"{100 * limits.max_jog_speed_m_s:.1f} cm/s limit",
        )
    return OK


def first_refusal(*results: CommandResult) -> CommandResult:
    """The first refusal among ``results``, or the last result if all accept."""
    for result in results:
        if not result.accepted:
            return result
    return results[-1] if results else OK
