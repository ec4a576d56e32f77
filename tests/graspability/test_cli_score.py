"""``limbero score`` as a user runs it: the real installed command in a subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

LIMBERO = Path(sys.executable).with_name("limbero")


# Generous: a whole process that may build the synthetic field (open3d) or compile the kernels
# (a cold cache), on a machine twice as slow beside a busy neighbour (seen: > 120 s at load 12).
_TIMEOUT_S = 600.0


def _run(*args: str | Path, timeout: float = _TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LIMBERO), "score", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def _ascii_pcd(path: Path, points: np.ndarray, declared: int | None = None) -> Path:
    count = len(points) if declared is None else declared
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {count}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {count}\nDATA ascii\n"
    )
    body = "".join(f"{x} {y} {z}\n" for x, y, z in points)
    path.write_text(header + body)
    return path


def _assert_one_line_error(
    result: subprocess.CompletedProcess[str], file: Path, reason: str
) -> None:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"limbero score: {file}: ")
    assert reason in lines[0]
    assert "Traceback" not in result.stderr
    assert result.stdout == ""


@pytest.mark.slow
def test_testfield_summary_and_npz(testfield_pcd: Path, tmp_path: Path) -> None:
    out = tmp_path / "scored.npz"
    result = _run(testfield_pcd, "--out", out)
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip()
    assert len(line.splitlines()) == 1
    assert "108745 points, 34965 candidates, 1885 graspable" in line
    assert "49 clusters" in line and "seconds:" in line and "score " in line
    data = np.load(out)
    k = 34965
    assert data["points_input"].shape == (k, 3) and data["points_plane"].shape == (k, 3)
    assert data["ijk"].shape == (k, 3) and data["score"].shape == (k,)
    assert data["score"].dtype.kind == "i" and data["score_float"].shape == (k,)
    assert data["graspable"].dtype == bool and int(data["graspable"].sum()) == 1885
    assert data["clusters_input"].shape == (49, 3)
    assert data["rotation"].shape == (3, 3) and data["centroid"].shape == (3,)
    assert float(data["voxel_size"]) == pytest.approx(0.002)
    rebuilt = data["points_plane"] @ data["rotation"].astype(np.float64).T + data["centroid"]
    np.testing.assert_allclose(rebuilt, data["points_input"], atol=1e-5)


@pytest.mark.slow
def test_json_with_z_threshold(testfield_pcd: Path) -> None:
    result = _run(testfield_pcd, "--z-threshold", "0.015", "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert (payload["candidates"], payload["graspable"], payload["clusters"]) == (22276, 1744, 38)
    assert payload["points"] == 108745
    seconds = payload["seconds"]
    assert {"downsample", "fill", "score", "cluster", "total"} <= set(seconds)
    assert seconds["total"] >= seconds["score"] > 0


@pytest.mark.slow
def test_default_synthetic_field_to_ply(tmp_path: Path) -> None:
    import open3d as o3d  # noqa: PLC0415 - only this test needs open3d (slow import)

    out = tmp_path / "synthetic.ply"
    result = _run("--voxel", "0.003", "--out", out, "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert payload["file"] == "synthetic test field" and payload["voxel_size_m"] == 0.003
    cloud = o3d.io.read_point_cloud(str(out))
    assert len(cloud.points) == payload["candidates"] > 0
    colours = np.asarray(cloud.colors)
    assert colours.shape == (payload["candidates"], 3)
    assert len(np.unique(colours, axis=0)) >= 2  # coloured by score, not one flat colour
    # scored from its scanner, the field has graspable rock tops (the normal faces the scanner)
    assert payload["graspable"] >= 100 and payload["clusters"] >= 5


def test_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.pcd"
    _assert_one_line_error(_run(missing), missing, "no such file")


def test_empty_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty.pcd"
    empty.write_bytes(b"")
    _assert_one_line_error(_run(empty), empty, "empty")


def test_truncated_file(tmp_path: Path) -> None:
    pts = np.random.default_rng(0).random((10, 3))
    truncated = _ascii_pcd(tmp_path / "cut.pcd", pts, declared=50)
    result = _run(truncated)
    assert result.returncode == 2
    assert result.stderr.startswith(f"limbero score: {truncated}: ")
    assert len(result.stderr.strip().splitlines()) == 1


def test_all_nan(tmp_path: Path) -> None:
    nan = _ascii_pcd(tmp_path / "nan.pcd", np.full((5, 3), np.nan))
    _assert_one_line_error(_run(nan), nan, "NaN")


def test_single_point(tmp_path: Path) -> None:
    one = _ascii_pcd(tmp_path / "one.pcd", np.array([[1.0, 2.0, 3.0]]))
    _assert_one_line_error(_run(one), one, "single point")


def test_collinear(tmp_path: Path) -> None:
    t = np.linspace(0, 1, 50)
    line = _ascii_pcd(tmp_path / "line.pcd", np.column_stack([t, 2 * t, 0.5 + 0 * t]))
    _assert_one_line_error(_run(line), line, "collinear")


def test_planar_degenerate(tmp_path: Path) -> None:
    same = _ascii_pcd(tmp_path / "same.pcd", np.ones((20, 3)))
    _assert_one_line_error(_run(same), same, "planar-degenerate")


def test_patch_smaller_than_the_gripper_has_no_candidates(tmp_path: Path) -> None:
    # valid input, but no 88 x 88 voxel window fits inside a 5 cm patch: an empty map, no error
    rng = np.random.default_rng(1)
    bumps = 1 + 0.002 * rng.random(400)
    patch = np.column_stack([rng.random(400) * 0.05, rng.random(400) * 0.05, bumps])
    small = _ascii_pcd(tmp_path / "small.pcd", patch)
    result = _run(small, "--json")
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)
    assert (payload["candidates"], payload["graspable"], payload["clusters"]) == (0, 0, 0)


def test_perfectly_flat_scan_is_refused(tmp_path: Path) -> None:
    # every fill node of a perfect plane interpolates to exactly 0, which the reference drops
    g = np.linspace(0, 0.3, 30)
    gx, gy = np.meshgrid(g, g)
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.ones(gx.size)])
    flat = _ascii_pcd(tmp_path / "flat.pcd", grid)
    _assert_one_line_error(_run(flat), flat, "occlusion fill produced no points")


def test_unknown_gripper(testfield_pcd: Path) -> None:
    result = _run(testfield_pcd, "--gripper", "octopus")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "limbero score: octopus: unknown gripper 'octopus'; presets: hubrobo, limbero, scar-e"
    )


def test_bad_voxel(testfield_pcd: Path) -> None:
    result = _run(testfield_pcd, "--voxel", "-1")
    assert result.returncode == 2
    assert "invalid setting voxel_size_m" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_bad_output_suffix(testfield_pcd: Path, tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    _assert_one_line_error(_run(testfield_pcd, "--out", target), target, ".npz or .ply")
    assert not target.exists()


def test_progress_line_on_long_runs(capsys: pytest.CaptureFixture[str]) -> None:
    from graspability._cli_score import _Progress  # noqa: PLC0415 - the private helper

    quiet = _Progress(enabled=True, after_s=3600.0)
    quiet("fill", 2, 8)
    quiet.close()
    assert capsys.readouterr().err == ""
    shown = _Progress(enabled=True, after_s=0.0)
    shown("fill", 2, 8)
    shown("score", 5, 8)
    shown.close()
    err = capsys.readouterr().err
    assert "[3/8] fill" in err and "[6/8] score" in err and err.endswith("\r")
    off = _Progress(enabled=False, after_s=0.0)
    off("fill", 2, 8)
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_beyond_reference_flags(testfield_pcd: Path) -> None:
    base = json.loads(_run(testfield_pcd, "--voxel", "0.004", "--json").stdout)
    wide = _run(testfield_pcd, "--voxel", "0.004", "--below-plane", "--dense-fill", "--json")
    assert wide.returncode == 0, wide.stderr
    assert json.loads(wide.stdout)["candidates"] > base["candidates"]
