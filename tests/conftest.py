"""Project-wide fixtures: where the shared (unlicensed, never committed) scans live."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; skip with a reason when absent, but fail under CI=true."""
    if not SHARED_DATA.is_dir():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"shared data missing under CI: {SHARED_DATA}")
        pytest.skip(f"shared data not present at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session", autouse=True)
def field_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generated clouds are cached for this session only (the servers the tests start inherit
    it): tests never read a stale cache from an earlier checkout, nor fill the user's."""
    folder = tmp_path_factory.mktemp("limbero-cache")
    os.environ["LIMBERO_CACHE_DIR"] = str(folder)
    return folder
