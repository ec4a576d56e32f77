"""The disk cache of generated clouds: same bytes as a build, rebuilt when broken or stale."""

from __future__ import annotations

import types
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from graspability import _field_cache
from graspability._field_cache import cache_key, cached_points


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("LIMBERO_CACHE_DIR", str(tmp_path))
    return tmp_path


def _counting_build(points: np.ndarray) -> tuple[list[int], Callable[[], np.ndarray]]:
    calls: list[int] = []

    def build() -> np.ndarray:
        calls.append(1)
        return points

    return calls, build


def test_second_call_reads_the_same_bytes_without_building(cache: Path) -> None:
    points = np.random.default_rng(1).normal(size=(500, 3)).astype(np.float32)
    calls, build = _counting_build(points)
    first = cached_points("field.npy", build)
    second = cached_points("field.npy", build)
    assert len(calls) == 1
    assert second.tobytes() == first.tobytes() == points.tobytes()
    assert (cache / "field.npy").is_file()
    assert not list(cache.glob("*.tmp"))


def test_a_broken_or_malformed_entry_is_rebuilt(cache: Path) -> None:
    points = np.ones((10, 3), np.float32)
    (cache / "broken.npy").write_bytes(b"not a numpy file")
    calls, build = _counting_build(points)
    assert np.array_equal(cached_points("broken.npy", build), points)
    np.save(cache / "wrong.npy", np.ones((10, 2), np.float64))
    assert np.array_equal(cached_points("wrong.npy", build), points)
    assert len(calls) == 2
    assert np.load(cache / "wrong.npy").shape == (10, 3)  # replaced by the good build


def test_an_unwritable_cache_still_returns_the_build(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache directory should be")
    monkeypatch.setenv("LIMBERO_CACHE_DIR", str(blocker / "sub"))
    points = np.zeros((4, 3), np.float32)
    calls, build = _counting_build(points)
    assert np.array_equal(cached_points("x.npy", build), points)
    assert np.array_equal(cached_points("x.npy", build), points)
    assert len(calls) == 2


def test_the_key_follows_the_generator_source_and_the_arguments(tmp_path: Path) -> None:
    source = tmp_path / "gen.py"
    source.write_text("A = 1\n")
    module = types.ModuleType("gen")
    module.__file__ = str(source)
    key = cache_key(module, "field", (0, 60.0))
    assert key == cache_key(module, "field", (0, 60.0))
    assert key != cache_key(module, "field", (1, 60.0))
    source.write_text("A = 2\n")  # the generator changed: a new entry
    assert key != cache_key(module, "field", (0, 60.0))


def test_cache_dir_order(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("LIMBERO_CACHE_DIR", str(tmp_path / "explicit"))
    assert _field_cache.cache_dir() == tmp_path / "explicit"
    monkeypatch.delenv("LIMBERO_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _field_cache.cache_dir() == tmp_path / "xdg" / "limbero"
