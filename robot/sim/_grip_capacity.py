"""What a grip holds: capacity from the rock under the palm, and the wall's hidden weak holds.

The model (the paper's holding tests, made a function of the map):

- The **score** ``s`` at the foot is the graspability rule of
  :class:`graspability.GraspabilityLookup`: the best score [percent] of the scored points within
  the palm's search radius. It already measures the local geometry (how well the spine ring's
  mask fits the rock around the palm), so it is the geometric term.
- Below ``min_hold_score`` (50) the spines find nothing to hook into: the grip holds **nothing**,
  whatever else is true. From there the quality rises linearly to 1 at a score of 100:
  ``quality = (s - 50) / 50``.
- The **bearing fraction** ``b`` is the share of the scanned points under the palm (within the
  search radius, in the wall plane) whose height lies within ``bearing_depth_m`` of the palm's
  own height: the part of the palm that rests on the rock rather than over a hollow or off an
  edge. A flat wall bears fully.
- The grip holds ``F = F_max * quality * b`` [N] and ``M = M_max * quality * b`` [N·m] (the
  description's ``holding_force_n`` 150 N and ``holding_moment_nm`` 10 N·m, the paper's values on
  pumice): a perfect, fully bearing hold reaches the paper's figures, poorer rock less.
  The world compares the norm of the foot force with ``F`` and the norm of the tilting moment
  (none about the palm normal: the palm yaw is passive) with ``M``; either beyond its capacity
  and the grip slips.

**Weak holds** are the paper's unmeasurable factors (a flake that breaks, a dusty or polished
face): the map cannot see them. With :class:`WeakHolds` (``seed``, ``fraction``) the wall is cut
into ``cell_m`` squares; each square is weak with probability ``fraction`` (decided by the seed
alone, so the same seed gives the same wall). A weak square is either *brittle* (it holds its
normal capacity until the load reaches its break load, 15-60 N, then the rock breaks: the grip
slips and nothing within ``cell_m`` of where it broke holds again) or *slippery* (its capacity
is 15-35 % of normal). The holds the robot starts on are sound: the person who places it on
the wall tugs on each foot (:meth:`WeakHolds.tested_by_hand`).
The control cannot read them: they live in the world (``robot.sim``), which the control never
imports; only the truth channel reports a weak hold once a grip stands on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from graspability import GraspabilityLookup, WallFrame
from robot._description import GripperSettings
from robot.errors import ConfigError

HoldKind = Literal["sound", "brittle", "slippery", "broken"]
"""What the rock under a grip really is (hidden from the map and the control)."""

MIN_HOLD_SCORE = 50.0
"""Score [percent] below which a grip never holds."""


@dataclass(frozen=True)
class GripCapacity:
    """What one grip can hold at its spot.

    ``force_n`` [N] and ``moment_nm`` [N·m] are the capacities; ``score`` the map's best score
    under the palm (None off the scan; 100 on the flat wall), ``bearing`` the fraction of the palm
    that bears, ``kind`` the hidden nature of the rock, ``break_load_n`` [N] the load at which a
    brittle hold breaks (None otherwise).
    """

    force_n: float
    moment_nm: float
    score: float | None
    bearing: float
    kind: HoldKind = "sound"
    break_load_n: float | None = None

    @property
    def holds(self) -> bool:
        """Whether the grip holds anything at all."""
        return self.force_n > 0.0

    def exceeded_by(self, force_n: float, moment_nm: float) -> str | None:
        """Why a load of ``force_n`` [N] and ``moment_nm`` [N·m] makes it let go, or None."""
        if self.break_load_n is not None and force_n > self.break_load_n:
            return f"the rock broke at {force_n:.1f} N (a brittle hold)"
        if force_n > self.force_n:
            return f"{force_n:.1f} N beyond its {self.force_n:.1f} N capacity"
        if moment_nm > self.moment_nm:
            return f"{moment_nm:.2f} N·m beyond its {self.moment_nm:.2f} N·m capacity"
        return None


@dataclass(frozen=True)
class WeakHolds:
    """Seeded hidden weak holds of the simulated wall: ``fraction`` of the ``cell_m`` squares."""

    seed: int = 0
    fraction: float = 0.0
    cell_m: float = 0.03
    start_tested: bool = True
    """The robot is placed by hand, and the person who places it tugs on each start foot: the
    rock under the start feet is then sound (False: it is whatever the seed says)."""
    broken: list[tuple[float, float]] = field(default_factory=list, compare=False, hash=False)
    tested: list[tuple[float, float]] = field(default_factory=list, compare=False, hash=False)
    """Where a person tested the rock by hand (the start holds: whoever places the robot
    tugs on each foot): sound within ``cell_m`` of these, whatever the seed says."""

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"weak hold seed must be a non-negative integer, got {self.seed!r}")
        if not (math.isfinite(self.fraction) and 0.0 <= self.fraction <= 1.0):
            raise ConfigError(f"weak hold fraction must be in [0, 1], got {self.fraction}")
        if not (math.isfinite(self.cell_m) and 0.005 <= self.cell_m <= 1.0):
            raise ConfigError(f"weak hold cell_m must be in [0.005, 1] m, got {self.cell_m}")

    def cell(self, s_m: float, t_m: float) -> tuple[int, int]:
        """The square of wall coordinates (s, t) [m]."""
        return (math.floor(s_m / self.cell_m), math.floor(t_m / self.cell_m))

    def kind_at(self, s_m: float, t_m: float) -> tuple[HoldKind, float]:
        """``(kind, value)`` at (s, t): value is the break load [N] of a brittle hold, the
        capacity factor of a slippery one, 1 for a sound one, 0 for a broken one."""
        i, j = self.cell(s_m, t_m)
        if any(math.hypot(s_m - s, t_m - t) < self.cell_m for s, t in self.broken):
            return "broken", 0.0
        if self.fraction <= 0.0 or any(math.hypot(s_m - s, t_m - t) < self.cell_m
                                       for s, t in self.tested):
            return "sound", 1.0
        rng = np.random.default_rng([self.seed, i & 0xFFFFFFFF, j & 0xFFFFFFFF])
        draw, kind, value = rng.random(3)
        if draw >= self.fraction:
            return "sound", 1.0
        if kind < 0.5:
            return "brittle", 15.0 + 45.0 * float(value)
        return "slippery", 0.15 + 0.20 * float(value)

    def tested_by_hand(self, s_m: float, t_m: float) -> None:
        """The rock at (s, t) was tested by hand and holds (see :attr:`tested`)."""
        self.tested.append((float(s_m), float(t_m)))

    def break_at(self, s_m: float, t_m: float) -> None:
        """The rock at (s, t) broke: nothing within ``cell_m`` of it holds again."""
        self.broken.append((float(s_m), float(t_m)))


class GripCapacityModel:
    """The capacity of a grip at a point of the wall (see the module text).

    ``lookup`` is the scored terrain (None: a flat wall that bears everywhere at score 100),
    ``weak`` the hidden weak holds (None: none).
    """

    def __init__(
        self,
        gripper: GripperSettings,
        lookup: GraspabilityLookup | None,
        *,
        wall: WallFrame,
        weak: WeakHolds | None = None,
        min_hold_score: float = MIN_HOLD_SCORE,
        bearing_depth_m: float = 0.008,
    ) -> None:
        if not 0.0 <= min_hold_score < 100.0:
            raise ConfigError(f"min_hold_score must be in [0, 100), got {min_hold_score}")
        self.gripper = gripper
        self.lookup = lookup
        self.wall = wall
        self.weak = weak
        self.min_hold_score = float(min_hold_score)
        self.bearing_depth_m = float(bearing_depth_m)

    def quality(self, score: float | None) -> float:
        """0 below ``min_hold_score`` (or off the scan), rising linearly to 1 at 100."""
        if score is None or score < self.min_hold_score:
            return 0.0
        return min(1.0, (score - self.min_hold_score) / (100.0 - self.min_hold_score))

    def bearing(self, foot_w: np.ndarray) -> float:
        """Fraction of the scanned points under the palm within ``bearing_depth_m`` of it."""
        lookup = self.lookup
        if lookup is None:
            return 1.0
        heights = lookup.heights_under(foot_w, self.gripper.grasp_search_radius_m)
        if not heights.size:
            return 0.0
        h = float(self.wall.height(foot_w))
        return float(np.mean(np.abs(heights - h) <= self.bearing_depth_m))

    def at(self, foot_w: np.ndarray) -> GripCapacity:
        """The capacity of a grip whose palm centre is at ``foot_w`` (3,) [m, W]."""
        foot_w = np.asarray(foot_w, dtype=float).reshape(3)
        score = 100.0 if self.lookup is None else self.lookup.best_score(foot_w)
        bearing = self.bearing(foot_w)
        factor = self.quality(score) * bearing
        kind: HoldKind = "sound"
        break_load: float | None = None
        if self.weak is not None and factor > 0.0:
            s, t, _ = self.wall.to_wall(foot_w)
            kind, value = self.weak.kind_at(float(s), float(t))
            if kind == "broken":
                factor = 0.0
            elif kind == "slippery":
                factor *= value
            elif kind == "brittle":
                break_load = value
        return GripCapacity(
            force_n=self.gripper.holding_force_n * factor,
            moment_nm=self.gripper.holding_moment_nm * factor,
            score=score,
            bearing=bearing,
            kind=kind,
            break_load_n=break_load,
        )
