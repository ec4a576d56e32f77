"""The state estimator's base pose: the rigid fit of the stance kinematics to anchored feet.

The base pose ``T_world_base`` is the rigid fit of the feet as the kinematics puts them in the
base frame to where those feet were in the world when their grips were verified (feet that
hold do not move). A foot whose fitted world position drifts from its anchor is slipping.
Grip states live in :mod:`robot.control._grip_belief`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot.control._grip_belief import CLOSED_STATES, GripIntent, GripState
from robot.kinematics import rigid_fit

logger = logging.getLogger(__name__)

HOLDING_STATES: frozenset[str] = CLOSED_STATES
"""Closed grips that bit (``unverified`` or ``verified``); only ``verified`` ones are counted."""
__all__ = ["HOLDING_STATES", "BasePoseEstimator", "GripIntent", "GripState", "rigid_fit"]


@dataclass(frozen=True)
class PoseEstimate:
    """One estimate: base pose, each foot in W, and each holding foot's drift from its anchor."""

    T_world_base: NDArray[np.float64]
    feet_world: dict[str, NDArray[np.float64]]
    drift_m: dict[str, float]


class BasePoseEstimator:
    """Remembers where each gripping foot is in the world and fits the base pose to them.

    ``anchor(limb, ...)`` is called when a grip closes, ``forget(limb)`` when it opens.
    ``slip_threshold_m`` [m] is the drift that marks a foot slipping; the foot whose distances
    to the others changed is then left out of the fit (on two feet the fit keeps its rotation).
    """

    def __init__(self, T_world_base: NDArray[np.float64], slip_threshold_m: float = 0.01) -> None:
        self._T_world_base = np.asarray(T_world_base, dtype=float).copy()
        if self._T_world_base.shape != (4, 4):
            raise ValueError(f"T_world_base must be (4, 4), got {self._T_world_base.shape}")
        if slip_threshold_m <= 0:
            raise ValueError("slip_threshold_m must be > 0")
        self.slip_threshold_m = slip_threshold_m
        self._anchors: dict[str, NDArray[np.float64]] = {}

    @property
    def T_world_base(self) -> NDArray[np.float64]:
        """The latest base pose estimate (4, 4), a copy."""
        return self._T_world_base.copy()

    @property
    def anchors(self) -> dict[str, NDArray[np.float64]]:
        """Grip-time world positions [m] of the feet that hold, by limb (copies)."""
        return {limb: point.copy() for limb, point in self._anchors.items()}

    def anchor(self, limb: str, foot_base: NDArray[np.float64]) -> None:
        """Remember where ``limb``'s foot (given in B) is in W now: it has just gripped."""
        self._anchors[limb] = self._to_world(foot_base)
        logger.debug("anchored %s at %s", limb, self._anchors[limb])

    def forget(self, limb: str) -> None:
        """The foot let go: it no longer fixes the base."""
        self._anchors.pop(limb, None)

    def reset(
        self, T_world_base: NDArray[np.float64], feet_base: Mapping[str, NDArray[np.float64]]
    ) -> None:
        """Set the pose and re-anchor the given feet (B) at it."""
        self._T_world_base = np.asarray(T_world_base, dtype=float).copy()
        self._anchors = {limb: self._to_world(p) for limb, p in feet_base.items()}

    def update(
        self,
        feet_base: Mapping[str, NDArray[np.float64]],
        gravity_base: NDArray[np.float64] | None = None,
        gravity_world: NDArray[np.float64] | None = None,
    ) -> PoseEstimate:
        """Fit the base pose to the anchored feet (B positions from forward kinematics)."""
        anchored = [limb for limb in self._anchors if limb in feet_base]
        drift: dict[str, float] = {}
        if anchored:
            previous = self._T_world_base
            self._T_world_base = self._fit(anchored, feet_base, gravity_base, gravity_world)
            drift = self._drift(anchored, feet_base)
            if len(anchored) >= 3 and (max(drift.values()) > self.slip_threshold_m
                                       or self._largest_change(anchored, feet_base)
                                       > 0.5 * self.slip_threshold_m):
                # one foot sliding drags the fit, and spreads its drift over the others (on
                # three feet the fit may show another one worst): the slider is the foot whose
                # distances to the others changed; fit to the others, measure it against them
                worst = self._moved_against_the_others(anchored, feet_base)
                steady = [limb for limb in anchored if limb != worst]
                self._T_world_base = previous  # two feet keep the rotation: not the dragged one
                self._T_world_base = self._fit(steady, feet_base, gravity_base, gravity_world)
                drift = self._drift(anchored, feet_base)
        feet_world = {limb: self._to_world(p) for limb, p in feet_base.items()}
        return PoseEstimate(self.T_world_base, feet_world, drift)

    def _fit(
        self,
        limbs: list[str],
        feet_base: Mapping[str, NDArray[np.float64]],
        gravity_base: NDArray[np.float64] | None,
        gravity_world: NDArray[np.float64] | None,
    ) -> NDArray[np.float64]:
        base = np.array([feet_base[limb] for limb in limbs], dtype=float)
        world = np.array([self._anchors[limb] for limb in limbs], dtype=float)
        return rigid_fit(
            base,
            world,
            gravity_base=gravity_base,
            gravity_world=gravity_world,
            gravity_weight=0.01,
            prior_rotation=self._T_world_base[:3, :3],
        )

    def _distance_change(self, a: str, b: str,
                         feet_base: Mapping[str, NDArray[np.float64]]) -> float:
        """How much the distance [m] between two anchored feet changed since they gripped
        (frame-free: a rigid motion of the base changes no distance, a sliding foot does)."""
        return abs(float(np.linalg.norm(feet_base[a] - feet_base[b]))
                   - float(np.linalg.norm(self._anchors[a] - self._anchors[b])))

    def _largest_change(self, limbs: list[str],
                        feet_base: Mapping[str, NDArray[np.float64]]) -> float:
        return max(self._distance_change(a, b, feet_base)
                   for i, a in enumerate(limbs) for b in limbs[i + 1:])

    def _moved_against_the_others(
        self, limbs: list[str], feet_base: Mapping[str, NDArray[np.float64]]
    ) -> str:
        """The anchored foot without which the others kept their distances to one another:
        a sliding foot changes only its own (a fit to three feet spreads its drift over all,
        under the slip threshold or onto another foot)."""
        return min(limbs, key=lambda limb: self._largest_change(
            [other for other in limbs if other != limb], feet_base))

    def _drift(
        self, limbs: list[str], feet_base: Mapping[str, NDArray[np.float64]]
    ) -> dict[str, float]:
        return {
            limb: math.hypot(*(self._to_world(feet_base[limb]) - self._anchors[limb]).tolist())
            for limb in limbs
        }

    def _to_world(self, point_base: NDArray[np.float64]) -> NDArray[np.float64]:
        p = np.asarray(point_base, dtype=float)
        return np.asarray(self._T_world_base[:3, :3] @ p + self._T_world_base[:3, 3])
