"""The loop guard: the stances a climb has stood in, so that it never steps back into one.

The gait's rules are local (the limb furthest behind steps; a limb far off its place steps
closer; a stretched limb steps in), and two of them can undo each other: on seed 0's 3 m wall
limb_3 stepped 3 cm forward onto a hold 12 cm off its place, then back closer to its place
(the base could not move), then forward again, for ever (another seed looped for 18 minutes).
A **stance** is where the base is and where the four feet are (estimated, in W). Two stances
are the same when the base is within ``BASE_RADIUS_M`` and every foot within
``REVISIT_RADIUS_M`` of the other's: the robot would be where it was, so the steps since made
no progress. The planner is given the stances of the climb so far and proposes no step that
ends in one of them; when nothing else is left it stops and says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.control.commands import LIMB_NAMES
from robot.planner._footholds import REVISIT_RADIUS_M, foot_world
from robot.planner._state import PlannerState

FloatArray = NDArray[np.float64]

BASE_RADIUS_M = 0.007
"""A base this close [m] to where it was is in the same place: more than the 2-5 mm the base
sags by when a limb lets go and grips again, less than the shortest base move (8 mm)."""
MAX_REMEMBERED = 4000
"""Stances a climb remembers at most (a bound on the work: the oldest are forgotten)."""


@dataclass(frozen=True)
class Stance:
    """Where the base centre (3,) and each limb's foot (3,) are [m, W]."""

    base_world: tuple[float, float, float]
    feet_world: tuple[tuple[float, float, float], ...]
    """In ``LIMB_NAMES`` order."""

    def foot(self, limb: str) -> FloatArray:
        """(3,) ``limb``'s foot [m, W]."""
        return np.asarray(self.feet_world[LIMB_NAMES.index(limb)], dtype=float)


def stance_of(description: RobotDescription, state: PlannerState) -> Stance:
    """The stance of an (estimated or predicted) state."""
    base = state.T_world_base[:3, 3]
    feet = tuple(tuple(float(v) for v in foot_world(description, state, limb))
                 for limb in LIMB_NAMES)
    return Stance((float(base[0]), float(base[1]), float(base[2])),
                  feet)  # type: ignore[arg-type]


def _near(a: FloatArray, b: FloatArray, radius: float) -> bool:
    return float(np.linalg.norm(a - b)) < radius


def revisited_footholds(
    visited: Sequence[Stance], now: Stance, limb: str
) -> tuple[FloatArray, ...]:
    """Where [m, W] ``limb`` stood in the visited stances that had the base and the other three
    feet where they are ``now``: stepping ``limb`` there would be back in that stance."""
    if not visited:
        return ()
    base = np.asarray(now.base_world)
    others = [name for name in LIMB_NAMES if name != limb]
    found = []
    for old in visited:
        if not _near(np.asarray(old.base_world), base, BASE_RADIUS_M):
            continue
        if all(_near(old.foot(name), now.foot(name), REVISIT_RADIUS_M) for name in others):
            found.append(old.foot(limb))
    return tuple(found)


def revisited_base(
    visited: Sequence[Stance], now: Stance, displacement_world: FloatArray
) -> bool:
    """Whether moving the base by ``displacement_world`` [m, W] from the stance ``now`` (the
    feet where they are) ends in a visited stance."""
    if not visited:
        return False
    after = np.asarray(now.base_world) + np.asarray(displacement_world, dtype=float)
    return any(
        _near(np.asarray(old.base_world), after, BASE_RADIUS_M)
        and all(_near(old.foot(name), now.foot(name), REVISIT_RADIUS_M) for name in LIMB_NAMES)
        for old in visited
    )


class LoopGuard:
    """The loop guard of one decision: the climb's ``visited`` stances and the stance ``now``
    (None: nothing visited, nothing excluded)."""

    def __init__(self, visited: Sequence[Stance] = (), now: Stance | None = None) -> None:
        self.visited = visited
        self.now = now if visited else None

    def footholds(self, limb: str) -> tuple[FloatArray, ...]:
        """:func:`revisited_footholds` of ``limb`` (none without a guard)."""
        if self.now is None:
            return ()
        return revisited_footholds(self.visited, self.now, limb)

    def base(self, displacement_world: FloatArray) -> bool:
        """:func:`revisited_base` of a base move (False without a guard)."""
        return self.now is not None and revisited_base(self.visited, self.now,
                                                       displacement_world)


def remember(visited: list[Stance], stance: Stance) -> None:
    """Add ``stance`` to a climb's ``visited`` (bounded by :data:`MAX_REMEMBERED`)."""
    visited.append(stance)
    if len(visited) > MAX_REMEMBERED:
        del visited[: len(visited) - MAX_REMEMBERED]
