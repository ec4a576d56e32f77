"""Fixed-size time-series buffers behind the live uPlot charts (joint torque, power)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


class RollingSeries:
    """The last ``capacity`` samples of ``n_series`` values against time (s).

    A ring buffer: appending never allocates, so 100 Hz telemetry costs nothing; ``arrays``
    returns copies in time order in the shape ``GuiUplotHandle.data`` wants.
    """

    def __init__(self, capacity: int, n_series: int) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be at least 2, got {capacity}")
        if n_series < 1:
            raise ValueError(f"n_series must be at least 1, got {n_series}")
        self._t = np.zeros(capacity, dtype=np.float64)
        self._y = np.zeros((n_series, capacity), dtype=np.float64)
        self._next = 0
        self._count = 0

    @property
    def capacity(self) -> int:
        """How many samples are kept."""
        return len(self._t)

    def __len__(self) -> int:
        return self._count

    @property
    def last_time_s(self) -> float | None:
        """Time [s] of the newest sample (None when empty)."""
        return float(self._t[(self._next - 1) % self.capacity]) if self._count else None

    def append(self, t_s: float, values: npt.ArrayLike) -> None:
        """Add one sample; ``values`` has one entry per series. Out-of-order times raise."""
        row = np.asarray(values, dtype=np.float64).reshape(-1)
        if row.shape != (self._y.shape[0],):
            raise ValueError(f"expected {self._y.shape[0]} values, got {row.shape[0]}")
        last = self.last_time_s
        if last is not None and t_s < last:
            raise ValueError("samples must arrive in time order")
        self._t[self._next] = t_s
        self._y[:, self._next] = row
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def clear(self) -> None:
        """Forget every sample (a seek in playback starts a fresh window)."""
        self._next = 0
        self._count = 0

    def arrays(self, *, time_offset_s: float = 0.0) -> tuple[npt.NDArray[np.float64], ...]:
        """(t - offset, y_0, ..., y_{n-1}), oldest first."""
        if self._count < self.capacity:
            idx = np.arange(self._count)
        else:
            idx = (np.arange(self.capacity) + self._next) % self.capacity
        return (self._t[idx] - time_offset_s, *(self._y[s, idx] for s in range(self._y.shape[0])))


def window_before(
    times_s: npt.NDArray[np.float64], cursor_s: float, span_s: float
) -> slice:
    """Slice of sorted ``times_s`` inside ``(cursor - span, cursor]`` (playback plots)."""
    lo = int(np.searchsorted(times_s, cursor_s - span_s, side="right"))
    hi = int(np.searchsorted(times_s, cursor_s, side="right"))
    return slice(lo, hi)
