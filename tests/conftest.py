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
