"""``limbero terrain synth`` through the real entry point, in a subprocess."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from graspability._io import load_point_cloud, read_pcd_viewpoint
from graspability._synth import synthetic_scan_origin, synthetic_test_field, wall_rotation

LIMBERO = Path(sys.executable).with_name("limbero")


def _limbero(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LIMBERO), *map(str, args)], capture_output=True, text=True, timeout=120, check=False
    )


def test_synth_writes_a_binary_pcd_both_readers_agree_on(tmp_path: Path) -> None:
    out = tmp_path / "field.pcd"
    done = _limbero("terrain", "synth", "--seed", "3", "--incline", "70", "--out", out)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("wrote ") and str(out) in done.stdout
    assert b"FIELDS x y z\n" in out.read_bytes()[:400]
    assert b"DATA binary\n" in out.read_bytes()[:400]
    ours = load_point_cloud(out)
    theirs = np.asarray(o3d.io.read_point_cloud(out).points).astype(np.float32)
    assert np.array_equal(ours, theirs)
    # Exactly the library's field for that seed and incline, and the scanner in VIEWPOINT.
    assert np.array_equal(ours, synthetic_test_field(seed=3, incline_deg=70.0))
    np.testing.assert_allclose(read_pcd_viewpoint(out), synthetic_scan_origin(70.0), atol=1e-12)


def test_defaults_are_seed_0_at_60_degrees(tmp_path: Path) -> None:
    out = tmp_path / "default.pcd"
    assert _limbero("terrain", "synth", "--out", out).returncode == 0
    assert np.array_equal(load_point_cloud(out), synthetic_test_field())


def test_width_and_height_make_a_taller_wall_byte_for_byte(tmp_path: Path) -> None:
    first, second = tmp_path / "a.pcd", tmp_path / "b.pcd"
    for out in (first, second):
        done = _limbero("terrain", "synth", "--width", "0.8", "--height", "2.5", "--out", out)
        assert done.returncode == 0, done.stderr
    assert first.read_bytes() == second.read_bytes()
    points = load_point_cloud(first).astype(np.float64)
    wall = points @ wall_rotation(60.0)
    assert np.abs(wall[:, 0]).max() <= 0.4 and np.abs(wall[:, 1]).max() <= 1.25
    assert wall[:, 1].max() - wall[:, 1].min() > 2.4  # the whole height is scanned
    np.testing.assert_allclose(
        read_pcd_viewpoint(first), synthetic_scan_origin(width_m=0.8, height_m=2.5), atol=1e-12
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--width", "0.1"], "--width must be within 0.2..20.0 m"),
        (["--height", "25"], "--height must be within 0.2..20.0 m"),
        (["--height", "nan"], "--height must be within 0.2..20.0 m"),
        (["--incline", "120"], "--incline must be within 0..90"),
        (["--incline", "nan"], "--incline must be within 0..90"),
        (["--seed", "-4"], "seed must be a non-negative integer"),
        (["--out-name"], None),  # an argparse usage error also exits 2
    ],
)
def test_bad_arguments_exit_2(tmp_path: Path, args: list[str], needle: str | None) -> None:
    out = tmp_path / "field.pcd"
    done = _limbero("terrain", "synth", *args, "--out", out)
    assert done.returncode == 2
    if needle is not None:
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"limbero terrain: {needle}")
    assert not out.exists()


def test_missing_output_folder_is_one_line_exit_2(tmp_path: Path) -> None:
    out = tmp_path / "no" / "such" / "field.pcd"
    done = _limbero("terrain", "synth", "--out", out)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not exist" in lines[0] and str(out) in lines[0]
    assert done.stdout == ""


def test_wrong_extension_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "field.ply"
    done = _limbero("terrain", "synth", "--out", out)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"limbero terrain: --out must end in .pcd, got '{out}'"
    ]
    assert not out.exists()


def test_output_that_is_a_folder_is_one_line_exit_2(tmp_path: Path) -> None:
    out = tmp_path / "taken.pcd"
    out.mkdir()
    done = _limbero("terrain", "synth", "--out", out)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write" in lines[0]
    assert out.is_dir() and not list(tmp_path.glob(".*partial"))


def test_no_action_is_a_usage_error() -> None:
    done = _limbero("terrain")
    assert done.returncode == 2
    assert "ACTION" in done.stderr
