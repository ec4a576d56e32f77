"""Gripper geometry and matching settings as runtime data (the reference's ``#define``s).

The reference compiles its gripper and thresholds in; here they are pydantic models read from
TOML presets under ``configs/grippers/`` (``limbero``, ``scar-e``, ``hubrobo``) or from any
TOML file with the same ``[gripper]`` / ``[matching]`` tables, so one binary serves every
gripper and every voxel size.
"""

from __future__ import annotations

import importlib.resources
import logging
import os
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

logger = logging.getLogger(__name__)

GRIPPER_CONFIG_DIR: Path = Path(str(importlib.resources.files("graspability") / "grippers"))
"""The shipped presets: package data ``graspability/grippers`` (in the source tree a link to
the top-level ``configs/grippers``, in a wheel the files themselves)."""


class GripperGeometry(BaseModel):
    """Spine-gripper dimensions in millimetres and degrees (spec B0, the reference's order).

    Millimetres because that is how the reference states them; the mask builder converts them
    to voxels for whatever voxel size is in use.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(min_length=1)
    palm_diameter_mm: float = Field(gt=0)
    palm_diameter_of_finger_joints_mm: float = Field(gt=0)
    finger_length_mm: float = Field(gt=0)
    spine_length_mm: float = Field(gt=0)
    spine_depth_mm: float = Field(gt=0)
    opening_angle_deg: float = Field(gt=0, lt=90)
    closing_angle_deg: float = Field(gt=0, lt=90)
    opening_spine_radius_mm: float = Field(gt=0)
    opening_spine_depth_mm: float = Field(gt=0)
    closing_height_mm: float = Field(gt=0)
    margin_of_top_solid_diameter_mm: float = Field(ge=0)
    inside_margin_of_bottom_void_diameter_mm: float = Field(ge=0)

    @property
    def cluster_tolerance_m(self) -> float:
        """Euclidean-cluster tolerance: the palm diameter in metres (independent of voxel size)."""
        return self.palm_diameter_mm / 1000.0


class MatchingSettings(BaseModel):
    """Voxel-matching settings (the reference's ``settings.hpp`` thresholds), SI units."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    voxel_size_m: float = Field(default=0.002, gt=0.0002, le=0.1)
    solid_voxel_threshold: int = Field(default=100, ge=1)
    """TSV: a window with at most this many solid voxels is penalised (when g >= 60 %)."""
    extra_sheet: int = Field(default=3, ge=1)
    """H_add: the candidate sits at mask layer ``extra_sheet`` counted from the palm (>= 1, so
    the window holds the candidate itself; at most the mask height, checked when scoring)."""
    z_threshold_m: float = Field(default=0.0, ge=0.0)
    """Candidates lie at least this far above the regression plane (reference ships 0.015)."""
    graspability_threshold_percent: float = Field(default=90.0, ge=-1e9, le=100.0)
    dense_fill: bool = False
    """Beyond the reference (spec A4): fill-grid spacing at most the voxel size, so the terrain
    is a closed surface instead of the reference's sparse lattice. Off in compatibility mode."""
    candidates_below_plane: bool = False
    """Beyond the reference (spec A4): every solid voxel is a candidate, also below the
    regression plane (concave regions), and the graspable rule drops its z condition."""
    cluster_min_points: int = Field(default=1, ge=1)
    cluster_max_points: int = Field(default=25_000, ge=1)

    @model_validator(mode="after")
    def _cluster_bounds(self) -> MatchingSettings:
        if self.cluster_max_points < self.cluster_min_points:
            raise ValueError("cluster_max_points must be >= cluster_min_points")
        return self


class GripperConfigError(ValueError):
    """A gripper preset or TOML file that is missing or invalid; the message names it."""


def available_grippers() -> list[str]:
    """Names of the presets shipped under ``configs/grippers/``."""
    return sorted(p.stem for p in GRIPPER_CONFIG_DIR.glob("*.toml"))


def _resolve(name_or_path: str | os.PathLike[str]) -> Path:
    text = os.fspath(name_or_path)
    candidate = Path(text)
    if candidate.suffix == ".toml" or os.sep in text or candidate.exists():
        if not candidate.is_file():
            raise GripperConfigError(f"{text}: gripper file not found")
        return candidate
    preset = GRIPPER_CONFIG_DIR / f"{text.lower()}.toml"
    if not preset.is_file():
        choices = ", ".join(available_grippers())
        raise GripperConfigError(f"unknown gripper {text!r}; presets: {choices}")
    return preset


def _read_tables(name_or_path: str | os.PathLike[str]) -> tuple[Path, dict[str, Any]]:
    path = _resolve(name_or_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise GripperConfigError(f"{path}: cannot read gripper TOML: {exc}") from exc
    return path, data


def _validated(path: Path, model: type[BaseModel], table: Any, what: str) -> Any:
    if not isinstance(table, dict):
        raise GripperConfigError(f"{path}: missing [{what}] table")
    try:
        return model.model_validate(table)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or what
        raise GripperConfigError(f"{path}: [{what}] {where}: {first['msg']}") from exc


def load_gripper(name_or_path: str | os.PathLike[str]) -> GripperGeometry:
    """Read a gripper's geometry from a preset name (``limbero``) or a TOML path.

    Raises
    ------
    GripperConfigError
        Unknown preset, unreadable file, or a value out of range (the message names which).
    """
    path, data = _read_tables(name_or_path)
    geometry: GripperGeometry = _validated(path, GripperGeometry, data.get("gripper"), "gripper")
    return geometry


def load_matching_settings(name_or_path: str | os.PathLike[str]) -> MatchingSettings:
    """Read the ``[matching]`` table that goes with a gripper preset (defaults where absent)."""
    path, data = _read_tables(name_or_path)
    settings: MatchingSettings = _validated(
        path, MatchingSettings, data.get("matching", {}), "matching"
    )
    return settings
