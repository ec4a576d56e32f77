"""Analytic inverse kinematics: foot position + surface normal -> joint angles, or why not.

The yaw-pitch-pitch joints place the wrist; the wrist pitch then turns the palm so its normal is
the surface normal. A limb's palm normal always lies in the limb plane (spanned by the radial
direction and B's z), so when the requested normal is not in that plane the closest achievable one
is used: its projection onto the plane, normalised.
"""

from __future__ import annotations

import math

import numpy as np

from robot._description import LimbDescription
from robot.errors import UnreachableError

_TOL = 1e-9


def _wrap(angle_rad: float) -> float:
    """Angle in (-pi, pi]."""
    wrapped = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def _vector3(value: object, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (3,) vector in the base frame, got {value!r}")
    return arr


def _limit_violations(limb: LimbDescription, q: list[float]) -> list[str]:
    return [
        f"{j.name} would be {value:.3f} rad, limits [{j.lower_rad:.3f}, {j.upper_rad:.3f}] rad"
        for j, value in zip(limb.joints, q, strict=True)
        if not j.within_limits(value)
    ]


def _planar_solutions(
    limb: LimbDescription, radial_m: float, height_m: float, n_r: float, n_z: float
) -> tuple[list[list[float]], str]:
    """In-plane (pitch1, pitch2, wrist) solutions for a foot at (radial_m, height_m) from mount."""
    geo = limb.geometry
    theta_gripper = math.atan2(-n_z, -n_r)
    wrist_r = radial_m - geo.wrist_to_palm_m * math.cos(theta_gripper)
    wrist_z = height_m - geo.wrist_to_palm_m * math.sin(theta_gripper)
    dx = wrist_r - geo.yaw_to_pitch1_m
    dz = wrist_z
    dist = math.hypot(dx, dz)
    l2, l3 = geo.thigh_m, geo.shank_m
    reach_max, reach_min = l2 + l3, abs(l2 - l3)
    if dist > reach_max + 1e-9:
        return [], (
            f"the wrist would be {dist:.4f} m from the pitch1 axis, beyond the limb's reach of "
            f"{reach_max:.4f} m (thigh + shank)"
        )
    if dist < reach_min - 1e-9:
        return [], (
            f"the wrist would be {dist:.4f} m from the pitch1 axis, closer than the limb's minimum "
            f"of {reach_min:.4f} m"
        )
    cos_knee = (dist * dist - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
    knee = math.acos(min(1.0, max(-1.0, cos_knee)))
    solutions = []
    for q2 in (-knee, knee) if knee > 0.0 else (0.0,):
        q1 = math.atan2(dz, dx) - math.atan2(l3 * math.sin(q2), l2 + l3 * math.cos(q2))
        q1 = _wrap(q1)
        q3 = _wrap(theta_gripper - q1 - q2)
        solutions.append([q1, q2, q3])
    return solutions, ""


def limb_inverse(
    limb: LimbDescription,
    foot_in_base: object,
    normal_in_base: object,
    *,
    check_limits: bool = True,
) -> np.ndarray:
    """Joint angles ``(4,)`` [rad] that put the palm centre at ``foot_in_base`` [m, B] with the
    palm parallel to a surface of outward normal ``normal_in_base`` (closest achievable).

    Among the branches (yaw forward/backward, knee up/down) the one inside every joint limit is
    returned (the closest to the nominal stance if several are). Raises ``UnreachableError``
    saying why: out of reach, too close, normal perpendicular to the limb plane, or which joint
    would pass which limit. With ``check_limits=False`` the knee-up forward branch is returned
    regardless of limits (for previews that report the violation themselves).
    """
    foot = _vector3(foot_in_base, "foot_in_base")
    normal = _vector3(normal_in_base, "normal_in_base")
    norm = float(np.linalg.norm(normal))
    if norm < _TOL:
        raise UnreachableError(f"{limb.name}: surface normal {normal.tolist()} has zero length")
    normal = normal / norm
    rel = foot - np.asarray(limb.mount_xyz_in_base_m, dtype=float)
    rho = math.hypot(rel[0], rel[1])
    if rho < 1e-9:
        raise UnreachableError(f"{limb.name}: foot target lies on the yaw axis (yaw undefined)")
    phi = math.atan2(rel[1], rel[0])
    reasons: list[str] = []
    candidates: list[list[float]] = []
    for radial_sign in (1.0, -1.0):
        yaw = _wrap(phi - limb.mount_yaw_rad + (0.0 if radial_sign > 0 else math.pi))
        radial_dir = np.array([math.cos(phi), math.sin(phi), 0.0]) * radial_sign
        n_r = float(normal @ radial_dir)
        n_z = float(normal[2])
        if math.hypot(n_r, n_z) < 1e-6:
            reasons.append(
                f"the surface normal {normal.round(4).tolist()} is perpendicular to the limb plane"
            )
            continue
        planar, why = _planar_solutions(limb, radial_sign * rho, float(rel[2]), n_r, n_z)
        if why:
            reasons.append(why)
        candidates.extend([yaw, *sol] for sol in planar)
    if not candidates:
        raise UnreachableError(
            f"{limb.name}: foot {foot.round(4).tolist()} m unreachable: {reasons[0]}"
        )
    if not check_limits:
        return np.array(candidates[0])
    inside = [q for q in candidates if not _limit_violations(limb, q)]
    if not inside:
        violations = _limit_violations(limb, candidates[0])
        raise UnreachableError(
            f"{limb.name}: foot {foot.round(4).tolist()} m needs a joint past its limit: "
            + "; ".join(violations)
        )
    nominal = limb.nominal_stance.as_array()
    best = min(inside, key=lambda q: float(np.sum((np.array(q) - nominal) ** 2)))
    return np.array(best)
