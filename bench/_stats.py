"""The one percentile every benchmark prints, so a p50 or p99 means the same in every figure.

Linear interpolation between the two nearest order statistics (numpy's default ``linear``
method, also ``statistics.quantiles(..., method="inclusive")``): the p50 is the median that
``statistics.median`` gives, and a p99 of a short run does not jump to the maximum the way the
nearest rank does. Pure Python, so the host probe (``_host.py``) runs without numpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


def percentile(values: Iterable[float], percent: float) -> float:
    """The ``percent`` (0..100) percentile of ``values``, linearly interpolated.

    Raises ``ValueError`` for no values or a percent outside 0..100.
    """
    ordered = sorted(float(v) for v in values)
    if not ordered:
        raise ValueError("percentile of no values")
    if not 0.0 <= percent <= 100.0:
        raise ValueError(f"percent must be in 0..100, got {percent}")
    rank = (len(ordered) - 1) * percent / 100.0
    low = math.floor(rank)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (rank - low)
