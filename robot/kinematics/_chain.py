"""The limb as a chain of joint axes in the base frame: the one place its geometry is written down.

A limb hangs off the base at its mount (``mount_xyz_in_base_m``, yawed ``mount_yaw_deg`` about B's
z). The yaw joint turns about B's z through the mount; every link then lies in the vertical plane
spanned by the radial unit vector ``r = (cos(psi + q0), sin(psi + q0), 0)`` and B's z. The three
pitch joints (pitch1, pitch2, wrist) turn about ``a = r x z``, so a positive angle lifts the distal
link from ``r`` towards ``+z`` (away from the wall). Absolute link angles in that plane are
``theta_thigh = q1``, ``theta_shank = q1 + q2``, ``theta_gripper = q1 + q2 + q3``.

The **foot** is the palm centre, where the gripper touches the rock: ``wrist_to_palm_m`` from the
wrist axis along the gripper direction ``g = cos(theta_gripper) r + sin(theta_gripper) z``. The
palm normal points from the palm back into the gripper, ``-g``; it equals the surface's outward
normal when the palm lies flat on the surface. The passive palm yaw turns about that normal
through the foot, so it moves neither the foot nor the normal.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from robot._description import LimbDescription


class LimbChain(NamedTuple):
    """Joint origins and axes of one limb at a configuration, all in the base frame B [m].

    ``origins_in_base (4,3)``: a point on each joint axis (yaw at the mount, then pitch1, pitch2,
    wrist). ``axes_in_base (4,3)``: unit joint axes. ``foot_in_base (3,)``: palm centre.
    ``palm_normal_in_base (3,)``: unit palm normal. ``radial_in_base (3,)``: the limb plane's ``r``.
    ``link_angles_rad (3,)``: absolute in-plane angles of thigh, shank, gripper.
    """

    origins_in_base: np.ndarray
    axes_in_base: np.ndarray
    foot_in_base: np.ndarray
    palm_normal_in_base: np.ndarray
    radial_in_base: np.ndarray
    link_angles_rad: np.ndarray


def as_joint_vector(q: object) -> np.ndarray:
    """``q`` as a float ``(4,)`` array; raises ``ValueError`` naming the shape otherwise."""
    arr = np.asarray(q, dtype=float)
    if arr.shape != (4,):
        raise ValueError(f"q must have shape (4,) [yaw, pitch1, pitch2, wrist], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"q must be finite, got {arr.tolist()}")
    return arr


def limb_chain(limb: LimbDescription, q: object) -> LimbChain:
    """Joint origins/axes, foot and palm normal of ``limb`` at joint angles ``q`` [rad]."""
    q0, q1, q2, q3 = as_joint_vector(q).tolist()
    geo = limb.geometry
    phi = limb.mount_yaw_rad + q0
    c, s = math.cos(phi), math.sin(phi)
    t1 = q1
    t2 = q1 + q2
    t3 = q1 + q2 + q3
    mx, my, mz = limb.mount_xyz_in_base_m
    # in-plane coordinates (radial r, height z) of each axis, then mapped to B; plain floats
    # because numpy's per-call overhead dominates on 3-vectors
    r1 = geo.yaw_to_pitch1_m
    r2, z2 = r1 + geo.thigh_m * math.cos(t1), geo.thigh_m * math.sin(t1)
    r3, z3 = r2 + geo.shank_m * math.cos(t2), z2 + geo.shank_m * math.sin(t2)
    gr, gz = math.cos(t3), math.sin(t3)
    r4, z4 = r3 + geo.wrist_to_palm_m * gr, z3 + geo.wrist_to_palm_m * gz
    origins = np.array(
        [
            [mx, my, mz],
            [mx + r1 * c, my + r1 * s, mz],
            [mx + r2 * c, my + r2 * s, mz + z2],
            [mx + r3 * c, my + r3 * s, mz + z3],
        ]
    )
    axes = np.array([[0.0, 0.0, 1.0], [s, -c, 0.0], [s, -c, 0.0], [s, -c, 0.0]])  # z, r x z
    return LimbChain(
        origins_in_base=origins,
        axes_in_base=axes,
        foot_in_base=np.array([mx + r4 * c, my + r4 * s, mz + z4]),
        palm_normal_in_base=np.array([-gr * c, -gr * s, -gz]),
        radial_in_base=np.array([c, s, 0.0]),
        link_angles_rad=np.array([t1, t2, t3]),
    )


def point_jacobian(chain: LimbChain, point_in_base: np.ndarray, last_joint: int = 3) -> np.ndarray:
    """``(3,4)`` d(point)/dq [m/rad] of a point fixed to the link after joint ``last_joint``.

    Column j is ``axis_j x (point - origin_j)`` for the joints up to ``last_joint``, zero beyond.
    """
    a = chain.axes_in_base.T
    lever = (np.asarray(point_in_base, dtype=float) - chain.origins_in_base).T
    # the cross products written out on rows: np.cross costs ~10x more on tiny arrays
    jac = np.empty((3, 4))
    jac[0] = a[1] * lever[2] - a[2] * lever[1]
    jac[1] = a[2] * lever[0] - a[0] * lever[2]
    jac[2] = a[0] * lever[1] - a[1] * lever[0]
    jac[:, last_joint + 1 :] = 0.0
    return jac
