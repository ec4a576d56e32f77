"""Stability on fewer than three grips: what the release override must still respect.

With three or more gripping feet the margin is the support polygon's
(:func:`robot.control._grip_stability.grip_stability_margin`). With two, the support is the
line between them: tumbling about that line (either way: no foot on either side stops it) is
resisted only by the two grips' holding moments; tumbling about an axis through one foot across
the line (the way that lifts the other foot; the other way the wall carries that foot) also by
the other grip's pull. With one, only that grip's moment resists gravity's moment about it.
The margin is the same quantity as for a polygon: the smallest net restoring moment over those
axes divided by the weight [m]. A release override may leave two grips only where it stays
above the required margin, so the override never lets go below what keeps the robot on the
wall. At the nominal stance on 60° (half the rated grip counted): the diagonal pairs keep
3.8 cm, the rear pair 6.2 cm, the side pairs -3.3 cm and the front pair -12.7 cm.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot.control._grip_stability import grip_stability_margin
from robot.control._prediction import StancePredictor
from robot.statics import robot_com_world

FloatArray = NDArray[np.float64]


def support_margin_m(
    feet_world: ArrayLike,
    com_world: ArrayLike,
    mass_kg: float,
    *,
    gravity_world: ArrayLike,
    outward_world: ArrayLike,
    holding_force_n: float,
    holding_moment_nm: float,
) -> float:
    """Gripping tumble margin [m] of any number of gripping feet (n, 3) [m, W].

    Three or more: the polygon margin. Two: the line and the axes across it at each foot. One:
    the grip's moment against gravity's in-plane moment about it. None: ``-inf`` (nothing
    holds). ``outward_world`` (out of the wall) orients the plane; ``holding_force_n`` [N] and
    ``holding_moment_nm`` [N·m] are what one grip may pull and resist.
    """
    feet = np.asarray(feet_world, dtype=float).reshape(-1, 3)
    if feet.shape[0] >= 3:
        return grip_stability_margin(
            feet, com_world, mass_kg, gravity_world=gravity_world, outward_world=outward_world,
            holding_force_n=holding_force_n, holding_moment_nm=holding_moment_nm,
        )
    if feet.shape[0] == 0:
        return -math.inf
    com = np.asarray(com_world, dtype=float).reshape(3)
    weight_vector = mass_kg * np.asarray(gravity_world, dtype=float).reshape(3)
    weight = float(np.linalg.norm(weight_vector))
    normal = np.asarray(outward_world, dtype=float).reshape(3)
    normal = normal / np.linalg.norm(normal)
    line = feet[-1] - feet[0]
    line = line - float(line @ normal) * normal
    if feet.shape[0] == 1 or float(np.linalg.norm(line)) < 1e-6:
        moment = np.cross(com - feet[0], weight_vector)
        in_plane = moment - float(moment @ normal) * normal
        held = holding_moment_nm * feet.shape[0]
        return (held - float(np.linalg.norm(in_plane))) / weight
    along = line / np.linalg.norm(line)
    across = np.cross(normal, along)
    # about the line either way nothing but the two moments resists (no foot lies off it);
    # about an axis across it at one foot, only the way that lifts the other foot: the other
    # way pushes that foot into the wall, which carries it
    axes = [(feet[0], along), (feet[0], -along), (feet[0], -across), (feet[1], across)]
    margins = []
    for point, axis in axes:
        inward = np.cross(normal, axis)  # tumbling about +axis lifts the feet on this side
        tumbling = float(np.cross(com - point, weight_vector) @ axis)
        levers = np.clip((feet - point) @ inward, 0.0, None)
        restoring = holding_force_n * float(levers.sum()) + holding_moment_nm * feet.shape[0]
        margins.append((restoring - tumbling) / weight)
    return float(min(margins))


def stance_support_margin_m(
    predictor: StancePredictor,
    T_world_base: FloatArray,
    q_by_limb: Mapping[str, FloatArray],
    stance: Collection[str],
) -> float:
    """:func:`support_margin_m` of the ``stance`` feet at joint angles ``q_by_limb`` [rad], with
    the predictor's gravity and the share of each grip's rating it counts on."""
    if len(stance) >= 3:
        return predictor.margin_m(T_world_base, q_by_limb, stance)
    feet = predictor.feet_world(T_world_base, q_by_limb, sorted(stance))
    com, mass = robot_com_world(predictor.description, T_world_base, q_by_limb)
    return support_margin_m(
        np.array(list(feet.values())).reshape(-1, 3), com, mass,
        gravity_world=predictor.gravity_world, outward_world=T_world_base[:3, 2],
        holding_force_n=predictor.holding_force_n, holding_moment_nm=predictor.holding_moment_nm,
    )
