"""The one rigid fit (Kabsch): the pose that best maps points seen in one frame onto another.

The simulated world fits the base pose to the anchored feet; the state estimator fits it to the
feet where they gripped. Both use this function.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def rigid_fit(
    points_base: ArrayLike,
    points_world: ArrayLike,
    *,
    gravity_base: ArrayLike | None = None,
    gravity_world: ArrayLike | None = None,
    gravity_weight: float = 1.0,
    prior_rotation: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """``T_world_base`` (4, 4) that best maps ``points_base`` (N, 3) onto ``points_world`` [m].

    Least squares (Kabsch, never a reflection). A measured gravity direction (``gravity_base``
    <-> ``gravity_world``) adds one direction pair, weighted by ``gravity_weight`` [m^2], so two
    feet and an IMU fix the pose. When the points alone (and no gravity) leave the rotation
    undetermined (fewer than three non-collinear points) the ``prior_rotation`` (3, 3) is kept
    (identity if None) and only the translation is fitted. Raises ``ValueError`` on mismatched or
    empty point sets.
    """
    base = np.asarray(points_base, dtype=float).reshape(-1, 3)
    world = np.asarray(points_world, dtype=float).reshape(-1, 3)
    if base.shape != world.shape or base.shape[0] == 0:
        raise ValueError(
            f"need matching non-empty (N, 3) point sets, got {base.shape}, {world.shape}"
        )
    centroid_base = base.mean(axis=0)
    centroid_world = world.mean(axis=0)
    cross = (base - centroid_base).T @ (world - centroid_world)
    if gravity_base is not None and gravity_world is not None:
        g_b = np.asarray(gravity_base, dtype=float).reshape(3)
        g_w = np.asarray(gravity_world, dtype=float).reshape(3)
        cross = cross + gravity_weight * np.outer(g_b / np.linalg.norm(g_b),
                                                  g_w / np.linalg.norm(g_w))
    u, singular, vt = np.linalg.svd(cross)
    if singular[1] > 1e-9 * max(float(singular[0]), 1e-12):
        d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
        rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    else:
        rotation = (np.eye(3) if prior_rotation is None
                    else np.asarray(prior_rotation, dtype=float).reshape(3, 3))
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = centroid_world - rotation @ centroid_base
    return transform
