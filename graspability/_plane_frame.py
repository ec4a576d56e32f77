"""Least-squares regression plane and the rigid transform into its frame (spec B3).

The scorer works in a frame whose z is the terrain's mean normal, so "above the plane" and
"window height" mean the same thing on any wall. The frame can also be injected (e.g. from the
robot's IMU, or the reference's own frame for a parity check).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ._errors import TerrainError

logger = logging.getLogger(__name__)

_F = np.float32


@dataclass(frozen=True)
class PlaneFrame:
    """The regression-plane frame P expressed in the input frame I.

    Attributes
    ----------
    centroid : (3,) float32
        Origin of P in I, metres.
    rotation : (3, 3) float32
        Columns are P's axes in I: ``[x, -y, n]`` with n the plane normal (det +1).
        ``p_input = rotation @ p_plane + centroid``.
    """

    centroid: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        centroid = np.asarray(self.centroid, dtype=_F).reshape(-1)
        rotation = np.asarray(self.rotation, dtype=_F)
        if centroid.shape != (3,) or rotation.shape != (3, 3):
            raise ValueError(
                f"frame needs a (3,) centroid and a (3, 3) rotation, got {centroid.shape} "
                f"and {rotation.shape}"
            )
        if not (np.all(np.isfinite(centroid)) and np.all(np.isfinite(rotation))):
            raise ValueError("frame centroid and rotation must be finite")
        r64 = rotation.astype(np.float64)
        if not np.allclose(r64.T @ r64, np.eye(3), atol=1e-4) or np.linalg.det(r64) < 0:
            raise ValueError("frame rotation must be a proper rotation matrix (R^T R = I, det +1)")
        centroid.setflags(write=False)
        rotation.setflags(write=False)
        object.__setattr__(self, "centroid", centroid)
        object.__setattr__(self, "rotation", rotation)

    @property
    def normal(self) -> np.ndarray:
        """The plane normal n in the input frame (third column of the rotation)."""
        return np.asarray(self.rotation[:, 2])

    def to_plane(self, points_input: np.ndarray) -> np.ndarray:
        """Input frame -> plane frame, float32, exactly as the reference computes it.

        ``p' = R^T p - R^T c`` as two products, each row summed ``a0*p0 + (a1*p1 + a2*p2)``
        in float32 with no fused multiply-add (Eigen's unrolled lazy product).
        """
        p = np.asarray(points_input, dtype=_F)
        r, c = self.rotation, self.centroid
        out = np.empty_like(p)
        for row in range(3):
            a0, a1, a2 = r[0, row], r[1, row], r[2, row]
            shift = a0 * c[0] + (a1 * c[1] + a2 * c[2])
            out[:, row] = (a0 * p[:, 0] + (a1 * p[:, 1] + a2 * p[:, 2])) - shift
        return out

    def to_input(self, points_plane: np.ndarray) -> np.ndarray:
        """Plane frame -> input frame (``R p' + c``), float32 result, computed in float64."""
        p = np.asarray(points_plane, dtype=np.float64)
        out = p @ self.rotation.astype(np.float64).T + self.centroid.astype(np.float64)
        return out.astype(_F)


def fit_plane_frame(
    points_input: np.ndarray, *, viewpoint: np.ndarray | None = None
) -> PlaneFrame:
    """Fit the reference's regression-plane frame to a cloud (spec B3).

    The centroid is the float32 mean of all points. The scatter leaves the last point out,
    as the reference's deviation matrix does (its last column stays zero); it is solved in
    float64, which agrees with the reference's float32 Eigen solve to about 1e-7 rad. The
    normal is flipped to point back toward the sensor, and the frame's x axis is the
    projection of the sensor-to-centroid direction onto the plane.

    Parameters
    ----------
    points_input : (N, 3) float32
        Downsampled cloud in the input frame, metres.
    viewpoint : (3,) float, optional
        Where the scanner stood, in the input frame [m]. The reference assumes the input
        origin (a sensor-frame cloud); a cloud stored in another frame (the synthetic field in
        W, a PCD with a VIEWPOINT) must say where its sensor was, or the normal would point
        into the wall. ``None`` or the origin gives the reference's frame exactly.

    Raises
    ------
    TerrainError
        Fewer than 3 points, collinear points, or a centroid on the normal through the
        origin (the frame's x axis is then undefined).
    """
    p = np.asarray(points_input, dtype=_F)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points_input must be (N, 3), got {p.shape}")
    if p.shape[0] < 3:
        raise TerrainError(f"a plane needs at least 3 points, got {p.shape[0]}")
    centroid = (p.astype(np.float64).sum(axis=0) / p.shape[0]).astype(_F)
    dev = (p[:-1] - centroid).astype(np.float64)
    scatter = dev.T @ dev
    eigvals, eigvecs = np.linalg.eigh(scatter)
    spread = float(eigvals[-1])
    if not spread > 0 or eigvals[1] <= 1e-12 * spread:
        raise TerrainError("points are collinear: no regression plane")
    normal = eigvecs[:, 0].astype(_F)
    normal = (normal / np.linalg.norm(normal)).astype(_F)
    toward = centroid
    if viewpoint is not None:
        view = np.asarray(viewpoint, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(view)):
            raise ValueError(f"viewpoint must be finite, got {view}")
        if view.any():
            toward = (centroid.astype(np.float64) - view).astype(_F)
    if float(np.dot(toward, normal)) > 0:
        normal = -normal
    cross = np.cross(toward, normal)
    norm = float(np.linalg.norm(cross.astype(np.float64)))
    if not norm > 1e-9:
        raise TerrainError(
            "the centroid lies on the plane normal through the viewpoint: the frame's x axis "
            "(projection of the centroid onto the plane) is undefined"
        )
    y_axis = (cross / _F(norm)).astype(_F)
    x_axis = np.cross(normal, y_axis).astype(_F)
    rotation = np.column_stack([x_axis, -y_axis, normal]).astype(_F)
    logger.debug("plane normal %s, centroid %s", normal, centroid)
    return PlaneFrame(centroid=centroid, rotation=rotation)
