"""What a headless climb prints when it ends: one JSON object with fixed keys."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

REPORT_KEYS: tuple[str, ...] = (
    "reached", "climbed_m", "goal_m", "steps", "base_moves", "sim_seconds", "wall_seconds",
    "operator_actions", "refusals", "faults", "slips", "falls", "min_stability_margin_m",
    "min_torque_margin_nm", "stopped_because",
)


@dataclass
class ClimbReport:
    """The outcome of a climb.

    ``climbed_m`` is how far the base rose along the slope in the simulated world (the truth,
    not the estimate) [m]; ``steps`` counts the swings done, ``base_moves`` the base moves;
    ``operator_actions`` what an operator had to do (start, confirmations, resumes); the
    margins are the smallest seen on the robot's own telemetry during the climb (stability
    with three or more grips [m], the limb joints' torque margin [N·m]; null if never seen).
    """

    reached: bool = False
    climbed_m: float = 0.0
    goal_m: float = 0.0
    steps: int = 0
    base_moves: int = 0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    operator_actions: int = 1
    refusals: int = 0
    faults: int = 0
    slips: int = 0
    falls: int = 0
    min_stability_margin_m: float | None = None
    min_torque_margin_nm: float | None = None
    stopped_because: str = ""

    def see_margins(self, stability_m: float, torque_nm: float) -> None:
        """Keep the smallest finite margins."""
        if math.isfinite(stability_m):
            self.min_stability_margin_m = (stability_m if self.min_stability_margin_m is None
                                           else min(self.min_stability_margin_m, stability_m))
        if math.isfinite(torque_nm):
            self.min_torque_margin_nm = (torque_nm if self.min_torque_margin_nm is None
                                         else min(self.min_torque_margin_nm, torque_nm))

    def as_json(self) -> dict[str, Any]:
        """The report as a JSON-ready dict, keys in :data:`REPORT_KEYS` order."""
        data = asdict(self)
        out: dict[str, Any] = {}
        for key in REPORT_KEYS:
            value = data[key]
            if isinstance(value, float):
                value = round(value, 4)
            out[key] = value
        return out
