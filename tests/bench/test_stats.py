"""The benchmarks' one percentile: numpy's linear definition, the median at 50."""

from __future__ import annotations

import importlib.util
import statistics
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_percentile_is_numpys_linear_one_and_the_median_at_50() -> None:
    stats = _load("_stats")
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 10, 101, 1000):
        values = rng.exponential(size=n).tolist()
        for q in (0, 1, 25, 50, 90, 99, 99.9, 100):
            assert stats.percentile(values, q) == pytest.approx(float(np.percentile(values, q)),
                                                                rel=1e-12, abs=1e-15)
        assert stats.percentile(values, 50) == pytest.approx(statistics.median(values))
    # the nearest rank gave 4.0 here (the maximum); linear interpolation gives 3.97
    assert stats.percentile([1.0, 2.0, 3.0, 4.0], 99) == pytest.approx(3.97)
    with pytest.raises(ValueError, match="no values"):
        stats.percentile([], 50)
    with pytest.raises(ValueError, match="0..100"):
        stats.percentile([1.0], 101)


def test_no_benchmark_defines_a_percentile_of_its_own() -> None:
    for script in BENCH.glob("*.py"):
        text = script.read_text()
        if script.name != "_stats.py":
            assert "def percentile" not in text and "def _percentile" not in text, script.name
            assert "np.percentile" not in text and "np.quantile" not in text, script.name
