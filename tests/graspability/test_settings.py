"""Gripper presets and matching settings: runtime data, validated, with clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from graspability._settings import (
    GRIPPER_CONFIG_DIR,
    GripperConfigError,
    MatchingSettings,
    available_grippers,
    load_gripper,
    load_matching_settings,
)


def test_presets_ship_with_the_reference_values() -> None:
    assert available_grippers() == ["hubrobo", "limbero", "scar-e"]
    limbero = load_gripper("limbero")
    assert (limbero.palm_diameter_mm, limbero.palm_diameter_of_finger_joints_mm) == (62, 69)
    assert (limbero.opening_angle_deg, limbero.closing_angle_deg) == (79, 42)
    assert limbero.cluster_tolerance_m == pytest.approx(0.062)
    scare = load_gripper("SCAR-E")
    assert (scare.opening_spine_radius_mm, scare.closing_height_mm) == (136, 90)
    scare_settings = load_matching_settings("scar-e")
    assert (scare_settings.solid_voxel_threshold, scare_settings.extra_sheet) == (120, 1)
    hub = load_gripper("hubrobo")
    assert (hub.palm_diameter_mm, hub.finger_length_mm) == (32, 15)


def test_config_dir_is_the_repository_configs_folder() -> None:
    assert GRIPPER_CONFIG_DIR.is_dir()
    assert (GRIPPER_CONFIG_DIR / "limbero.toml").is_file()


def test_load_from_path(tmp_path: Path) -> None:
    text = (GRIPPER_CONFIG_DIR / "hubrobo.toml").read_text()
    custom = tmp_path / "mine.toml"
    custom.write_text(text.replace('name = "HubRobo"', 'name = "Mine"'))
    assert load_gripper(custom).name == "Mine"
    assert load_matching_settings(str(custom)).voxel_size_m == pytest.approx(0.002)


def test_unknown_preset_lists_the_choices() -> None:
    with pytest.raises(GripperConfigError, match="unknown gripper 'nope'.*limbero"):
        load_gripper("nope")


def test_missing_file_is_named(tmp_path: Path) -> None:
    missing = tmp_path / "absent.toml"
    with pytest.raises(GripperConfigError, match="absent.toml: gripper file not found"):
        load_gripper(missing)


def test_out_of_range_value_names_the_field(tmp_path: Path) -> None:
    text = (GRIPPER_CONFIG_DIR / "limbero.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("opening_angle_deg = 79", "opening_angle_deg = 95"))
    with pytest.raises(GripperConfigError, match=r"bad.toml: \[gripper\] opening_angle_deg"):
        load_gripper(bad)


def test_broken_toml_is_reported(tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("[gripper\nname = 1")
    with pytest.raises(GripperConfigError, match="broken.toml: cannot read gripper TOML"):
        load_gripper(bad)


def test_matching_settings_validate() -> None:
    assert MatchingSettings().z_threshold_m == 0.0
    with pytest.raises(ValueError):
        MatchingSettings(voxel_size_m=0.0)
    with pytest.raises(ValueError):
        MatchingSettings(cluster_min_points=10, cluster_max_points=5)
    with pytest.raises(ValueError):
        MatchingSettings(z_threshold_m=-0.01)
