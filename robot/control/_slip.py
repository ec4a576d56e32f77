"""Slip and fall detection from what the servos measure.

A verified grip that lets go shows in three ways the hardware can see:

- its **joints unload**: the limb's measured joint torques, less those of its own weight,
  fall from what the stance put on it to almost nothing (the other grips take the robot);
- its **foot drifts**: forward kinematics puts the foot away from where it was anchored,
  relative to the other anchored feet;
- the **base pose jumps**: the estimate of the base moves by more than a step ever does.

``SlipDetector`` watches each verified limb's load against its own recent peak (a drop to under
``unload_fraction`` of it, by at least ``min_unload_nm``, held for ``confirm_ticks`` fresh
readings; each load is the median of the last five) and its
drift (over ``drift_m``), and the base's motion over ``jump_window_s``. Limbs under a pull test or
moving are exempt (their loads change on purpose) and their history restarts.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Collection, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

logger = logging.getLogger(__name__)

_MEDIAN_OF = 5
"""Loads are the median of this many readings (a garbled reply is not a slip)."""

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SlipSettings:
    """Thresholds of :class:`SlipDetector` (see the module docstring)."""

    unload_fraction: float = 0.35
    min_unload_nm: float = 1.5
    window_s: float = 0.6
    confirm_ticks: int = 3
    drift_m: float = 0.01
    jump_m: float = 0.02
    jump_window_s: float = 0.1
    exempt_after_s: float = 0.4


@dataclass(frozen=True)
class Slip:
    """One detected slip of ``limb`` (None: the base) with what was measured."""

    limb: str | None
    drift_m: float
    load_nm: float
    peak_nm: float
    jump_m: float = 0.0


class SlipDetector:
    """Watches the verified limbs' loads and drifts and the base's motion, tick by tick."""

    def __init__(self, settings: SlipSettings | None = None) -> None:
        self.settings = settings or SlipSettings()
        self._history: dict[str, deque[tuple[float, float]]] = {}
        self._raw: dict[str, deque[float]] = {}
        self._low_ticks: dict[str, int] = {}
        self._exempt_until: dict[str, float] = {}
        self._reported: set[str] = set()  # once per slip, until the limb leaves the watch
        self._poses: deque[tuple[float, FloatArray]] = deque()

    def forget(self, limb: str) -> None:
        """Start ``limb``'s history afresh (it opened, or its load changes on purpose)."""
        self._history.pop(limb, None)
        self._raw.pop(limb, None)
        self._low_ticks.pop(limb, None)
        self._reported.discard(limb)

    def update(
        self,
        now_s: float,
        loads_nm: Mapping[str, float],
        drift_m: Mapping[str, float],
        base_origin_world: FloatArray,
        exempt: Collection[str] = (),
    ) -> list[Slip]:
        """The slips seen this tick. ``loads_nm``: each verified limb's load [N·m] (its joint
        torques less its own weight's, norm); ``drift_m`` [m] per anchored limb; the base's
        estimated origin [m, W]; ``exempt``: limbs whose load changes on purpose now."""
        cfg = self.settings
        slips: list[Slip] = []
        for limb in exempt:
            self._exempt_until[limb] = now_s + cfg.exempt_after_s
            self.forget(limb)
        for limb in list(self._history) + list(self._reported):
            if limb not in loads_nm:
                self.forget(limb)
        for limb, reading in loads_nm.items():
            if limb in self._reported:
                continue
            if self._exempt_until.get(limb, -math.inf) > now_s or not math.isfinite(reading):
                self.forget(limb)
                continue
            raw = self._raw.setdefault(limb, deque(maxlen=_MEDIAN_OF))
            raw.append(reading)
            load = float(np.median(raw))  # one garbled reading is neither a peak nor a drop
            history = self._history.setdefault(limb, deque())
            history.append((now_s, load))
            while history and history[0][0] < now_s - cfg.window_s:
                history.popleft()
            peak = max(value for _, value in history)
            unloaded = load < cfg.unload_fraction * peak and peak - load >= cfg.min_unload_nm
            drift = float(drift_m.get(limb, 0.0))
            if unloaded or drift > cfg.drift_m:
                self._low_ticks[limb] = self._low_ticks.get(limb, 0) + 1
            else:
                self._low_ticks[limb] = 0
            if self._low_ticks[limb] >= cfg.confirm_ticks:
                slips.append(Slip(limb, drift, load, peak))
                self.forget(limb)
                self._reported.add(limb)
        origin = np.asarray(base_origin_world, dtype=float)
        self._poses.append((now_s, origin.copy()))
        while len(self._poses) > _MEDIAN_OF and self._poses[0][0] < now_s - cfg.jump_window_s:
            self._poses.popleft()
        poses = [pose for _, pose in self._poses]
        # the median of the latest readings against that of the window's first: one garbled
        # reading (a base 'moved' 234 mm for one tick) is not a fall
        k = min(3, len(poses))
        latest = np.median(np.array(poses[-k:]), axis=0)
        earliest = np.median(np.array(poses[:k]), axis=0)
        jump = float(np.linalg.norm(latest - earliest)) if len(poses) >= 2 * k else 0.0
        if jump > cfg.jump_m:
            slips.append(Slip(None, 0.0, 0.0, 0.0, jump))
            self._poses.clear()
        return slips
