"""Graspability fixtures: the reference's parity runs, read in place (never copied)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

# run name -> z-threshold of that run (metres)
PARITY_RUNS: dict[str, float] = {"testfield_L2": 0.0, "testfield_default": 0.015}


@dataclass(frozen=True)
class ParityRun:
    """One reference run on limbero_testfield.pcd at 2 mm (spec B11)."""

    name: str
    folder: Path
    z_threshold_m: float
    summary: dict[str, Any]

    def npz(self, name: str) -> Any:
        return np.load(self.folder / name)

    @property
    def mask(self) -> np.ndarray:
        return np.load(self.folder / "gripper_mask_xyz.npy")

    @property
    def reference_ijk(self) -> np.ndarray:
        cand = self.npz("candidates.npz")
        return np.column_stack([cand["i"], cand["j"], cand["k"]])


@pytest.fixture(scope="session")
def testfield_pcd(shared_data: Path) -> Path:
    return shared_data / "terrain" / "limbero_testfield.pcd"


@pytest.fixture(scope="session", params=sorted(PARITY_RUNS))
def parity_run(request: pytest.FixtureRequest, shared_data: Path) -> ParityRun:
    folder = shared_data / "reference" / request.param
    summary = json.loads((folder / "summary.json").read_text())
    return ParityRun(request.param, folder, PARITY_RUNS[request.param], summary)
