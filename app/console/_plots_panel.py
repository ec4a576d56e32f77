"""Live joint torque and actuator power plots (the paper's figure 8) with viser's uPlot."""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import viser
from viser import uplot

from app import protocol

from ._plot_buffer import RollingSeries

logger = logging.getLogger(__name__)

JOINT_PARTS: tuple[str, ...] = ("yaw", "pitch1", "pitch2", "wrist")
SERIES_COLORS: tuple[str, ...] = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd")
WINDOW_S = 30.0
MAX_POINTS = 400


def thin_window(
    arrays: tuple[np.ndarray, ...], *, window_s: float = WINDOW_S, max_points: int = MAX_POINTS
) -> tuple[np.ndarray, ...]:
    """The last ``window_s`` of (t, y...) arrays, every k-th sample so at most ``max_points``
    remain (the newest always kept), as float32: what a chart a few hundred pixels wide needs,
    at a fraction of the bytes."""
    t = arrays[0]
    keep = np.flatnonzero(t >= t[-1] - window_s) if len(t) else np.zeros(0, dtype=np.intp)
    step = max(1, -(-len(keep) // max_points))
    keep = keep[::-1][::step][::-1]
    return tuple(np.asarray(a[keep], dtype=np.float32) for a in arrays)


class PlotsPanel:
    """Total power [W] and the joint torques [N·m] of one limb over the last 30 s.

    ``add`` buffers every snapshot (any thread); ``refresh`` pushes the plots, at most
    ``max_rate_hz`` times a second, so 50 Hz telemetry does not flood the browser.
    """

    def __init__(self, server: viser.ViserServer, *, capacity: int = 3000,
                 max_rate_hz: float = 5.0) -> None:
        self._lock = threading.Lock()
        self._power = RollingSeries(capacity, 1)
        self._torque: dict[str, RollingSeries] = {
            limb: RollingSeries(capacity, len(JOINT_PARTS)) for limb in protocol.LIMB_NAMES
        }
        self._period_s = 1.0 / max_rate_hz
        self._last_push = 0.0
        self.limb = server.gui.add_dropdown(
            "Torques of", protocol.LIMB_NAMES, initial_value="limb_0"
        )
        empty = (np.zeros(2), np.zeros(2))
        self.power_plot = server.gui.add_uplot(
            data=empty,
            series=(uplot.Series(label="t (s)"),
                    uplot.Series(label="power (W)", stroke=SERIES_COLORS[4], width=2)),
            title="Actuator power, all servos (W)", aspect=2.0,
            scales={"x": uplot.Scale(time=False)},
        )
        self.torque_plot = server.gui.add_uplot(
            data=(np.zeros(2),) + tuple(np.zeros(2) for _ in JOINT_PARTS),
            series=(uplot.Series(label="t (s)"),) + tuple(
                uplot.Series(label=f"{part} (N·m)", stroke=SERIES_COLORS[i], width=2)
                for i, part in enumerate(JOINT_PARTS)
            ),
            title="Joint torque (N·m)", aspect=2.0,
            scales={"x": uplot.Scale(time=False)},
        )
        self.limb.on_update(self._on_limb)

    def _on_limb(self, _event: viser.GuiEvent) -> None:
        self.refresh(force=True)

    def clear(self) -> None:
        """Forget all samples (playback seek)."""
        with self._lock:
            self._clear_series()

    def _clear_series(self) -> None:
        self._power.clear()
        for series in self._torque.values():
            series.clear()

    def add(self, telemetry: protocol.Telemetry) -> None:
        """Buffer one snapshot; joints missing from it count as 0 N·m."""
        torque = {j.name: j.torque_nm for j in telemetry.joints}
        power = telemetry.power_total_w
        if power is None:
            power = sum(j.power_w or 0.0 for j in telemetry.joints)
        with self._lock:
            last = self._power.last_time_s
            if last is not None and telemetry.time_s < last:  # time went back: start afresh
                self._clear_series()
            self._power.append(telemetry.time_s, [power])
            for limb, series in self._torque.items():
                series.append(
                    telemetry.time_s, [torque.get(f"{limb}_{p}", 0.0) for p in JOINT_PARTS]
                )

    def refresh(self, *, force: bool = False) -> bool:
        """Push the last 30 s to the browser; returns whether it pushed."""
        now = time.monotonic()
        if not force and now - self._last_push < self._period_s:
            return False
        self._last_push = now
        with self._lock:
            power = self._power.arrays()
            torque = self._torque[str(self.limb.value)].arrays()
        if len(power[0]) < 2:
            return False
        self.power_plot.data = thin_window(power)
        self.torque_plot.data = thin_window(torque)
        return True

    def show_window(
        self,
        times_s: np.ndarray,
        power_w: np.ndarray,
        torques_nm: dict[str, np.ndarray],
    ) -> None:
        """Playback: draw given samples (times (M,), power (M,), limb → (4, M) torques)."""
        if len(times_s) < 2:
            return
        self.power_plot.data = (times_s, power_w)
        limb_torques = torques_nm[str(self.limb.value)]
        self.torque_plot.data = (times_s, *(row for row in limb_torques))
