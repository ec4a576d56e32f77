"""What the robot believes about one grip, from what the gripper servo measures.

A spine gripper's servo reports two things: its closure angle and its current. While it closes,
the current rises once the spines meet rock and resist (the worm gear then self-locks: a closed
gripper draws no holding current, so the *peak* current while closing is what tells). From them:

- full closure with no current rise: it **closed on nothing** (``slipped``, bite ``none``);
- a current rise that never reached the stop current before full closure: a **weak bite**;
- the stop current reached before full closure: a **firm bite**.

Either bite is only ``unverified``: the rock under the spines may still be too poor to hold (the
map's score, a hidden flake). Only a passed **pull test** (``robot/control/_pull_test.py``) makes a
grip ``verified``; a failed one, or a slip detected later (``robot/control/_slip.py``), makes it
``slipped``. The release interlock, the stability margin and the reboot check count verified
grips only. A grip closed when the robot started (placed by hand) is ``unverified`` until its
start-up pull test passes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

GripState = Literal["open", "closing", "unverified", "verified", "slipped", "opening"]
"""The one grip vocabulary (``app.protocol.GRIP_STATES`` is the same, tested)."""
GRIP_STATES: Final[tuple[str, ...]] = GripState.__args__  # type: ignore[attr-defined]
GripIntent = Literal["close", "open"] | None
Bite = Literal["none", "weak", "firm"]
CLOSED_STATES: Final[frozenset[str]] = frozenset({"unverified", "verified"})
"""Grips that are closed and bit on something (the foot may be anchored); not all are counted."""
COUNTED_STATES: Final[frozenset[str]] = frozenset({"verified"})
"""The only grips the release interlock, the stability margin and the reboot check count on."""


@dataclass(frozen=True)
class GripThresholds:
    """Gripper servo figures that decide a grip (worm-wheel side angles [rad], currents [A])."""

    open_rad: float
    closed_rad: float
    tolerance_rad: float
    stop_current_a: float
    bite_current_a: float
    closed_readings: int = 10
    """Readings at the closed position before a close is judged (10: 50 ms at 200 Hz): a
    gripper stopped early in its opening is still closed when it closes again, and its bite
    current rises only once the motor pushes against the rock."""


class GripBelief:
    """One limb's grip state machine (see the module docstring)."""

    def __init__(self, limb: str, thresholds: GripThresholds) -> None:
        self.limb = limb
        self.thresholds = thresholds
        self.state: GripState = "open"
        self.bite: Bite | None = None
        self.pull_test: Literal["passed", "failed"] | None = None
        self.reason = ""
        self._intent: GripIntent = None
        self._peak_a = 0.0
        self._closed_count = 0

    def start(self, position_rad: float) -> GripState:
        """First reading: a closed gripper (placed by hand) is unverified, else open."""
        t = self.thresholds
        if abs(position_rad - t.closed_rad) < abs(position_rad - t.open_rad):
            self.state = "unverified"
            self.reason = "closed when the robot started: not yet pull-tested"
        else:
            self.state = "open"
            self.reason = ""
        return self.state

    def update(self, intent: GripIntent, position_rad: float, current_a: float) -> GripState:
        """Step the state with the last grip command and the gripper's present reading."""
        t = self.thresholds
        if intent != self._intent:
            self._intent = intent
            if intent == "close":
                self._peak_a = 0.0
                self._closed_count = 0
                self.bite = None
                self.pull_test = None
                self.state = "closing"
                self.reason = "closing"
            elif intent == "open":
                self.bite = None
                self.pull_test = None
        if intent == "open":
            arrived = abs(position_rad - t.open_rad) <= t.tolerance_rad
            self.state = "open" if arrived else "opening"
            self.reason = "" if arrived else "opening"
            return self.state
        if intent is None or self.state != "closing":
            return self.state
        self._peak_a = max(self._peak_a, abs(current_a))
        at_closed = abs(position_rad - t.closed_rad) <= t.tolerance_rad
        self._closed_count = self._closed_count + 1 if at_closed else 0
        closed = self._closed_count >= t.closed_readings
        stopped = self._peak_a >= t.stop_current_a
        if not (closed or stopped):
            return self.state
        if stopped:
            self.bite = "firm"
        elif self._peak_a >= t.bite_current_a:
            self.bite = "weak"
        else:
            self.bite = "none"
        if self.bite == "none":
            self.state = "slipped"
            self.reason = (
                f"closed on nothing: full closure and the current never rose "
                f"(peak {self._peak_a:.2f} A, a bite shows {t.bite_current_a:.2f} A)"
            )
        else:
            self.state = "unverified"
            self.reason = (
                f"{self.bite} bite (peak {self._peak_a:.2f} A): waiting for its pull test"
            )
        return self.state

    def pull_result(self, passed: bool, reason: str) -> None:
        """A pull test ended: verified if it passed, slipped if not (only for a closed grip)."""
        if self.state not in CLOSED_STATES:
            return
        self.pull_test = "passed" if passed else "failed"
        self.state = "verified" if passed else "slipped"
        self.reason = f"pull test {self.pull_test}: {reason}"

    def slipped(self, reason: str) -> None:
        """A slip was detected on this grip: it holds nothing any more."""
        if self.state in CLOSED_STATES:
            self.state = "slipped"
            self.reason = reason
