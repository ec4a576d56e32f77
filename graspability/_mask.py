"""The gripper mask: which voxels of the window under a gripper must be solid (spec B6).

Reproduces the reference's ``creategrippermask`` bit for bit, float32 arithmetic and C
rounding (halves away from zero) included, because a different rounding gives a different
mask (85 instead of 88 voxels wide at 2 mm). Every layer is axisymmetric about the mask centre,
which the scorer uses to count by distance instead of cell by cell.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ._settings import GripperGeometry

logger = logging.getLogger(__name__)

_F = np.float32


def round_half_away(value: float | np.floating) -> float:
    """C ``round``: halves go away from zero (34.5 -> 35, -1.5 -> -2), unlike numpy's."""
    v = float(value)
    return math.copysign(math.floor(abs(v) + 0.5), v)


def round_half_away_array(values: np.ndarray) -> np.ndarray:
    """Element-wise C ``round`` (halves away from zero), same dtype as ``values``."""
    return np.copysign(np.floor(np.abs(values) + 0.5), values).astype(values.dtype, copy=False)


@dataclass(frozen=True)
class GripperMask:
    """The 0/1 window template, indexed ``solid[x][y][z]``, z = 0 the spine-tip layer.

    Attributes
    ----------
    solid : (S, S, H) bool
        True where the terrain should be solid for a good grasp. Local z grows upward like the
        terrain: z = H - 1 is the palm layer.
    half_size : float
        The reference's ``gripper_mask_half_size`` in voxels (may be x.5).
    top_solid_radius, clearance, bottom_void_radius : int
        Derived mask parameters in voxels (spec B6 table).
    voxel_size_m : float
        Voxel edge the mask was built for, metres.
    """

    solid: np.ndarray
    half_size: float
    top_solid_radius: int
    clearance: int
    bottom_void_radius: int
    voxel_size_m: float

    @property
    def size(self) -> int:
        """S, the window's x and y extent in voxels."""
        return int(self.solid.shape[0])

    @property
    def height(self) -> int:
        """H, the window's z extent in voxels."""
        return int(self.solid.shape[2])

    @property
    def half_index(self) -> int:
        """int(half): the candidate's local x and y index inside the window."""
        return int(self.half_size)

    def as_uint8(self) -> np.ndarray:
        """The mask as the parity data store it: 0/1 uint8, (S, S, H)."""
        return self.solid.astype(np.uint8)


def build_gripper_mask(gripper: GripperGeometry, voxel_size_m: float) -> GripperMask:
    """Build the reference's gripper mask for ``gripper`` at ``voxel_size_m`` metres.

    Parameters
    ----------
    gripper : GripperGeometry
        Dimensions in mm and degrees.
    voxel_size_m : float
        Voxel edge in metres (> 0).

    Raises
    ------
    ValueError
        If the voxel size is not positive or the gripper is smaller than one voxel.
    """
    if not voxel_size_m > 0:
        raise ValueError(f"voxel_size_m must be > 0, got {voxel_size_m}")
    ratio = _F(1.0 / (voxel_size_m * 1000.0))

    def vox(mm: float) -> np.float32:
        return _F(round_half_away(_F(mm) * ratio))

    palm = vox(gripper.palm_diameter_mm)
    pdfj = vox(gripper.palm_diameter_of_finger_joints_mm)
    finger = vox(gripper.finger_length_mm)
    spine = vox(gripper.spine_length_mm)
    spine_depth = vox(gripper.spine_depth_mm)
    opening_spine_radius = vox(gripper.opening_spine_radius_mm)
    closing_height = vox(gripper.closing_height_mm)
    margin_top = vox(gripper.margin_of_top_solid_diameter_mm)
    margin_bottom = vox(gripper.inside_margin_of_bottom_void_diameter_mm)

    half = _F(pdfj / _F(2) + finger + spine)
    size = int(_F(2) * half + _F(1))
    height = int(closing_height)
    if size < 1 or height < 1:
        raise ValueError(
            f"gripper {gripper.name!r} is smaller than one voxel at {voxel_size_m} m "
            f"(mask {size}x{size}x{height})"
        )
    top = _F(round_half_away((palm + margin_top) / _F(2)))
    clearance = _F(
        round_half_away(
            float((_F(size) - palm) / _F(2))
            * math.tan(math.radians(90.0 - gripper.opening_angle_deg))
        )
    )
    bottom_void = _F(
        round_half_away(
            float(palm / _F(2))
            + float(closing_height) * math.tan(math.radians(gripper.closing_angle_deg))
            - float(margin_bottom)
        )
    )
    opening_spine_depth = vox(gripper.opening_spine_depth_mm)
    if opening_spine_depth == 1:
        opening_spine_depth = _F(2)  # the reference's guard against dividing by zero

    # Distance of every 1-based cell (x_s, y_s) from the layer centre (half+1, half+1).
    idx = np.arange(1, size + 1, dtype=np.float64)
    off = float(half) + 1.0 - idx
    dist = np.sqrt(off[:, None] ** 2 + off[None, :] ** 2).astype(_F)

    spine_step = _F(round_half_away(half - (opening_spine_radius + spine_depth)))
    full_band_top = round_half_away(1.75 * float(clearance))
    solid = np.zeros((size, size, height), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for z_s in range(1, height + 1):
            zf = _F(z_s - 1)
            grippable = _F(top + (half - top) * zf / (clearance - _F(1)))
            unreachable = _F(half - spine_step * zf / (opening_spine_depth - _F(1)))
            layer = np.zeros((size, size), dtype=bool)
            if z_s <= clearance:
                layer |= dist < grippable
                layer |= dist > _F(2) * unreachable
            if z_s > clearance or z_s == height:
                layer |= dist > bottom_void
            if clearance < z_s < full_band_top:
                layer[:] = True
            solid[:, :, height - z_s] = layer
    logger.debug(
        "gripper mask %s at %.4f m: %dx%dx%d, %d solid",
        gripper.name, voxel_size_m, size, size, height, int(solid.sum()),
    )
    return GripperMask(
        solid=solid,
        half_size=float(half),
        top_solid_radius=int(top),
        clearance=int(clearance),
        bottom_void_radius=int(bottom_void),
        voxel_size_m=float(voxel_size_m),
    )
