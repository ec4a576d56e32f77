"""load_point_cloud: open3d parity on every shared scan and format; one test per bad input."""

from __future__ import annotations

import logging
import pickle
from pathlib import Path

import lzf
import numpy as np
import open3d as o3d
import pytest

from graspability._io import PointCloudError, load_point_cloud, read_pcd_viewpoint, write_pcd

RNG = np.random.default_rng(7)


def _open3d_xyz(path: Path) -> np.ndarray:
    """What open3d reads, with non-finite points removed, as float32."""
    cloud = o3d.io.read_point_cloud(path, remove_nan_points=True, remove_infinite_points=True)
    return np.asarray(cloud.points).astype(np.float32)


def _pcd_header(fields: list[tuple[str, int, str, int]], points: int, data: str) -> bytes:
    names = " ".join(f[0] for f in fields)
    sizes = " ".join(str(f[1]) for f in fields)
    types = " ".join(f[2] for f in fields)
    counts = " ".join(str(f[3]) for f in fields)
    return (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {names}\nSIZE {sizes}\nTYPE {types}\nCOUNT {counts}\n"
        f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n"
    ).encode()


# Fields like the real scans: extra floats before x y z, a U-typed field, 4 bytes of padding '_'.
MIXED_FIELDS = [("intensity", 4, "F", 1), ("x", 4, "F", 1), ("y", 4, "F", 1), ("z", 4, "F", 1),
                ("_", 1, "U", 4), ("rgb", 4, "U", 1)]  # fmt: skip
MIXED_DTYPE = np.dtype([("intensity", "<f4"), ("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                        ("pad", "u1", (4,)), ("rgb", "<u4")])  # fmt: skip


MIXED_NAMES = ("intensity", "x", "y", "z", "pad", "rgb")


def _mixed_records(xyz: np.ndarray) -> np.ndarray:
    record = np.zeros(len(xyz), dtype=MIXED_DTYPE)
    record["intensity"] = RNG.random(len(xyz))
    record["x"], record["y"], record["z"] = xyz.T
    record["pad"] = 0xAB
    record["rgb"] = RNG.integers(0, 2**24, len(xyz))
    return record


def _write_binary_pcd(path: Path, xyz: np.ndarray) -> None:
    path.write_bytes(_pcd_header(MIXED_FIELDS, len(xyz), "binary") + _mixed_records(xyz).tobytes())


def _compressed_payload(xyz: np.ndarray) -> bytes:
    record = _mixed_records(xyz)
    columns = b"".join(np.ascontiguousarray(record[name]).tobytes() for name in MIXED_NAMES)
    packed = lzf.compress(columns)
    return np.array([len(packed), len(columns)], "<u4").tobytes() + packed


def _write_compressed_pcd(path: Path, xyz: np.ndarray) -> None:
    header = _pcd_header(MIXED_FIELDS, len(xyz), "binary_compressed")
    path.write_bytes(header + _compressed_payload(xyz))


def _terrain_like(n: int = 500) -> np.ndarray:
    xy = RNG.uniform(-0.5, 0.5, (n, 2))
    z = 0.05 * np.sin(6 * xy[:, 0]) * np.cos(4 * xy[:, 1])
    return np.column_stack([xy, z]).astype(np.float32)


# ----------------------------------------------------------------------------- parity


def test_every_shared_scan_reads_exactly_as_open3d(shared_data: Path) -> None:
    files = sorted((shared_data / "terrain").glob("*.pcd"))
    assert len(files) >= 10
    for file in files:
        ours = load_point_cloud(file)
        reference = _open3d_xyz(file)
        assert ours.dtype == np.float32 and ours.shape == reference.shape, file.name
        assert np.array_equal(ours, reference), file.name


def test_binary_compressed_written_by_open3d_with_nans(tmp_path: Path) -> None:
    xyz = _terrain_like(2000).astype(np.float64)
    xyz[[3, 50, 1999], 1] = np.nan
    xyz[77, 2] = np.inf
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    cloud.normals = o3d.utility.Vector3dVector(RNG.random((len(xyz), 3)))
    for mode, compressed in (("binary_compressed", True), ("binary", False)):
        path = tmp_path / f"{mode}.pcd"
        assert o3d.io.write_point_cloud(path, cloud, compressed=compressed)
        assert f"DATA {mode}".encode() in path.read_bytes()[:1000]
        ours = load_point_cloud(path)
        assert len(ours) == len(xyz) - 4
        assert np.array_equal(ours, _open3d_xyz(path))


def test_ascii_pcd_with_extra_fields_and_nan(tmp_path: Path) -> None:
    xyz = _terrain_like(300)
    xyz[10] = np.nan
    rows = "\n".join(f"{0.5:.3f} {x:.9g} {y:.9g} {z:.9g} 0 0 0 0 {7}" for x, y, z in xyz)
    path = tmp_path / "ascii.pcd"
    path.write_bytes(_pcd_header(MIXED_FIELDS, len(xyz), "ascii") + rows.encode() + b"\n")
    ours = load_point_cloud(path)
    assert np.array_equal(ours, np.delete(xyz, 10, axis=0))
    assert np.array_equal(ours, _open3d_xyz(path))


def test_padding_and_unsigned_fields_are_skipped_binary(tmp_path: Path) -> None:
    xyz = _terrain_like()
    path = tmp_path / "mixed.pcd"
    _write_binary_pcd(path, xyz)
    assert np.array_equal(load_point_cloud(path), xyz)
    assert np.array_equal(load_point_cloud(path), _open3d_xyz(path))


def test_padding_and_unsigned_fields_are_skipped_compressed(tmp_path: Path) -> None:
    xyz = _terrain_like()
    path = tmp_path / "mixed_compressed.pcd"
    _write_compressed_pcd(path, xyz)
    assert np.array_equal(load_point_cloud(path), xyz)
    assert np.array_equal(load_point_cloud(path), _open3d_xyz(path))


@pytest.mark.parametrize("ascii_format", [False, True])
def test_ply_matches_open3d(tmp_path: Path, ascii_format: bool) -> None:
    xyz = _terrain_like(1000).astype(np.float64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    cloud.colors = o3d.utility.Vector3dVector(RNG.random((len(xyz), 3)))
    path = tmp_path / "cloud.ply"
    assert o3d.io.write_point_cloud(path, cloud, write_ascii=ascii_format)
    ours = load_point_cloud(path)
    assert np.array_equal(ours, _open3d_xyz(path))
    np.testing.assert_allclose(ours, xyz, atol=1e-6)


def test_xyz_matches_open3d(tmp_path: Path) -> None:
    xyz = _terrain_like(800).astype(np.float64)
    path = tmp_path / "cloud.xyz"
    assert o3d.io.write_point_cloud(path, o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz)))
    assert np.array_equal(load_point_cloud(path), _open3d_xyz(path))


def test_csv_with_header_picks_named_columns(tmp_path: Path) -> None:
    xyz = _terrain_like(50)
    lines = ["intensity,z,y,x"] + [f"1.0,{z!r},{y!r},{x!r}" for x, y, z in xyz.tolist()]
    path = tmp_path / "cloud.csv"
    path.write_text("\n".join(lines) + "\n")
    assert np.array_equal(load_point_cloud(path), xyz)


def test_csv_header_may_quote_and_capitalise_names(tmp_path: Path) -> None:
    xyz = _terrain_like(20)
    lines = ['"X","Y","Z","label"'] + [f"{x!r},{y!r},{z!r},1" for x, y, z in xyz.tolist()]
    path = tmp_path / "quoted.csv"
    path.write_text("\n".join(lines))
    assert np.array_equal(load_point_cloud(path), xyz)


def test_mesh_ply_reads_its_vertices_like_open3d(tmp_path: Path) -> None:
    mesh = o3d.geometry.TriangleMesh.create_sphere(radius=0.2, resolution=12)
    path = tmp_path / "mesh.ply"
    assert o3d.io.write_triangle_mesh(path, mesh)
    assert b"element face" in path.read_bytes()[:600]
    ours = load_point_cloud(path)
    assert np.array_equal(ours, _open3d_xyz(path))
    assert len(ours) == len(mesh.vertices)


def test_big_endian_ply_with_extra_properties(tmp_path: Path) -> None:
    xyz = _terrain_like(64)
    record = np.zeros(len(xyz), dtype=[("i", ">f4"), ("x", ">f4"), ("y", ">f4"), ("z", ">f4"),
                                       ("red", "u1")])  # fmt: skip
    record["x"], record["y"], record["z"] = xyz.T
    header = (
        "ply\nformat binary_big_endian 1.0\ncomment made by a test\n"
        f"element vertex {len(xyz)}\nproperty float intensity\nproperty float x\n"
        "property float y\nproperty float z\nproperty uchar red\nend_header\n"
    )
    path = tmp_path / "big.ply"
    path.write_bytes(header.encode() + record.tobytes())
    assert np.array_equal(load_point_cloud(path), xyz)


def test_ply_with_vertices_after_another_element_falls_back_to_open3d(tmp_path: Path) -> None:
    xyz = _terrain_like(30)
    header = (
        "ply\nformat ascii 1.0\nelement camera 1\nproperty float fov\n"
        f"element vertex {len(xyz)}\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n"
    )
    rows = "\n".join(f"{x!r} {y!r} {z!r}" for x, y, z in xyz.tolist())
    path = tmp_path / "camera_first.ply"
    path.write_text(header + "60.0\n" + rows + "\n")
    assert np.array_equal(load_point_cloud(path), _open3d_xyz(path))


def test_csv_without_header_uses_first_three_columns(tmp_path: Path) -> None:
    xyz = _terrain_like(50)
    path = tmp_path / "cloud.csv"
    path.write_text("\n".join(f"{x!r},{y!r},{z!r},9" for x, y, z in xyz.tolist()))
    assert np.array_equal(load_point_cloud(path), xyz)


def test_dropped_nan_points_are_counted_in_debug_log(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    xyz = _terrain_like(100)
    xyz[[1, 2, 3]] = np.nan
    path = tmp_path / "nan.pcd"
    _write_binary_pcd(path, xyz)
    with caplog.at_level(logging.DEBUG, logger="graspability._io"):
        points = load_point_cloud(path)
    assert len(points) == 97
    assert "dropped 3 of 100 non-finite points" in caplog.text


# ----------------------------------------------------------------------------- errors


def _error(path: Path) -> str:
    with pytest.raises(PointCloudError) as info:
        load_point_cloud(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    assert isinstance(info.value, ValueError)
    return message


def test_missing_file(tmp_path: Path) -> None:
    assert "no such file" in _error(tmp_path / "absent.pcd")


def test_error_survives_pickling_to_and_from_a_worker_process(tmp_path: Path) -> None:
    with pytest.raises(PointCloudError) as info:
        load_point_cloud(tmp_path / "absent.pcd")
    copy = pickle.loads(pickle.dumps(info.value))
    assert type(copy) is PointCloudError
    assert (copy.path, copy.reason, str(copy)) == (
        info.value.path,
        info.value.reason,
        str(info.value),
    )


def test_unknown_extension(tmp_path: Path) -> None:
    path = tmp_path / "cloud.las"
    path.write_bytes(b"LASF")
    message = _error(path)
    assert "unknown extension '.las'" in message and ".pcd" in message


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.pcd"
    path.write_bytes(b"")
    assert "empty" in _error(path)


def test_header_only_zero_points(tmp_path: Path) -> None:
    path = tmp_path / "zero.pcd"
    path.write_bytes(_pcd_header(MIXED_FIELDS, 0, "binary"))
    assert "no points" in _error(path)


def test_truncated_binary_data(tmp_path: Path) -> None:
    path = tmp_path / "cut.pcd"
    _write_binary_pcd(path, _terrain_like(100))
    path.write_bytes(path.read_bytes()[:-10])
    message = _error(path)
    assert "truncated" in message and "POINTS 100" in message


def test_truncated_ascii_data(tmp_path: Path) -> None:
    xyz = _terrain_like(20)
    rows = "\n".join(f"1 {x} {y} {z} 0 0 0 0 0" for x, y, z in xyz[:15])
    path = tmp_path / "cut_ascii.pcd"
    path.write_bytes(_pcd_header(MIXED_FIELDS, 20, "ascii") + rows.encode())
    message = _error(path)
    assert "truncated" in message and "15" in message


def test_truncated_compressed_data(tmp_path: Path) -> None:
    path = tmp_path / "cut_compressed.pcd"
    _write_compressed_pcd(path, _terrain_like(300))
    path.write_bytes(path.read_bytes()[:-100])
    assert "truncated" in _error(path)


def test_corrupt_compressed_sizes(tmp_path: Path) -> None:
    xyz = _terrain_like(300)
    payload = bytearray(_compressed_payload(xyz))
    payload[4:8] = np.array([12345], "<u4").tobytes()  # uncompressed size that fits no layout
    path = tmp_path / "bad_sizes.pcd"
    path.write_bytes(_pcd_header(MIXED_FIELDS, len(xyz), "binary_compressed") + bytes(payload))
    message = _error(path)
    assert "corrupt binary_compressed sizes" in message and "12345" in message


def test_corrupt_compressed_stream(tmp_path: Path) -> None:
    xyz = _terrain_like(300)
    payload = bytearray(_compressed_payload(xyz))
    payload[8:40] = b"\xff" * 32  # back-references before the start of the output
    path = tmp_path / "bad_stream.pcd"
    path.write_bytes(_pcd_header(MIXED_FIELDS, len(xyz), "binary_compressed") + bytes(payload))
    assert "corrupt binary_compressed data" in _error(path)


def test_all_nan_cloud(tmp_path: Path) -> None:
    path = tmp_path / "nan.pcd"
    _write_binary_pcd(path, np.full((40, 3), np.nan, np.float32))
    assert "all 40 points are NaN or infinite" in _error(path)


def test_single_point(tmp_path: Path) -> None:
    path = tmp_path / "one.xyz"
    path.write_text("0.1 0.2 0.3\n")
    assert "single point" in _error(path)


def test_single_finite_point_among_nans(tmp_path: Path) -> None:
    xyz = np.full((5, 3), np.nan, np.float32)
    xyz[2] = (1.0, 2.0, 3.0)
    path = tmp_path / "one_finite.pcd"
    _write_binary_pcd(path, xyz)
    assert "single point" in _error(path)


def test_collinear_points(tmp_path: Path) -> None:
    t = np.linspace(-1.0, 1.0, 200, dtype=np.float32)[:, None]
    xyz = (
        np.array([0.3, -0.2, 0.9], np.float32) * t + np.array([0.1, 0.2, 0.3], np.float32)
    ).astype(np.float32)
    path = tmp_path / "line.pcd"
    _write_binary_pcd(path, xyz)
    message = _error(path)
    assert "collinear" in message and "200" in message


def test_all_points_identical(tmp_path: Path) -> None:
    path = tmp_path / "same.pcd"
    _write_compressed_pcd(path, np.tile(np.array([0.5, 0.5, 0.5], np.float32), (30, 1)))
    message = _error(path)
    assert "identical" in message and "planar-degenerate" in message


def test_two_distinct_points_cannot_fit_a_plane(tmp_path: Path) -> None:
    xyz = np.array([[0, 0, 0]] * 10 + [[1, 1, 1]] * 10, np.float32)
    path = tmp_path / "two.csv"
    path.write_text("\n".join(f"{x},{y},{z}" for x, y, z in xyz))
    message = _error(path)
    assert "only 2 distinct points" in message and "planar-degenerate" in message


def test_three_non_collinear_points_are_accepted(tmp_path: Path) -> None:
    path = tmp_path / "three.xyz"
    path.write_text("0 0 0\n1 0 0\n0 1 0\n")
    assert load_point_cloud(path).shape == (3, 3)


def test_not_a_pcd_header(tmp_path: Path) -> None:
    path = tmp_path / "garbage.pcd"
    path.write_bytes(RNG.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    assert "no DATA line" in _error(path)


def test_pcd_without_xyz_fields(tmp_path: Path) -> None:
    path = tmp_path / "noxyz.pcd"
    path.write_bytes(_pcd_header([("a", 4, "F", 1), ("b", 4, "F", 1)], 2, "ascii") + b"1 2\n3 4\n")
    assert "no 'x' field" in _error(path)


def test_malformed_text_row(tmp_path: Path) -> None:
    path = tmp_path / "bad.xyz"
    path.write_text("0 0 0\n1 0 0\n0 one 0\n")
    assert "malformed" in _error(path)


def test_truncated_binary_ply(tmp_path: Path) -> None:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_terrain_like(100).astype(float)))
    path = tmp_path / "cut.ply"
    assert o3d.io.write_point_cloud(path, cloud)
    path.write_bytes(path.read_bytes()[:-7])
    assert "truncated" in _error(path)


# ----------------------------------------------------------------------------- writing


def test_write_pcd_round_trips_through_us_and_open3d(tmp_path: Path) -> None:
    xyz = _terrain_like(1000)
    path = write_pcd(xyz.astype(np.float64), tmp_path / "out.pcd", viewpoint_m=[0.1, -1.2, 0.7])
    assert path == tmp_path / "out.pcd"
    assert b"DATA binary\n" in path.read_bytes()[:400]
    assert np.array_equal(load_point_cloud(path), xyz)
    assert np.array_equal(_open3d_xyz(path), xyz)
    np.testing.assert_array_equal(read_pcd_viewpoint(path), [0.1, -1.2, 0.7])
    assert not list(tmp_path.glob(".*partial"))


def test_shared_scans_have_their_viewpoint_at_the_origin(shared_data: Path) -> None:
    scan = shared_data / "terrain" / "limbero_testfield.pcd"
    np.testing.assert_array_equal(read_pcd_viewpoint(scan), np.zeros(3))


@pytest.mark.parametrize(
    "bad",
    [np.zeros((0, 3)), np.zeros((5, 2)), np.array([[0.0, 0.0, np.nan]])],
    ids=["empty", "two-columns", "nan"],
)
def test_write_pcd_refuses_bad_points_and_writes_nothing(tmp_path: Path, bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="points"):
        write_pcd(bad, tmp_path / "bad.pcd")
    assert not list(tmp_path.iterdir())


def test_write_pcd_failure_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "keep.pcd"
    write_pcd(_terrain_like(10), target)
    before = target.read_bytes()
    with pytest.raises(ValueError, match="viewpoint"):
        write_pcd(_terrain_like(20), target, viewpoint_m=[1.0, 2.0])
    assert target.read_bytes() == before


def test_read_pcd_viewpoint_errors(tmp_path: Path) -> None:
    ply = tmp_path / "cloud.ply"
    ply.write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    with pytest.raises(PointCloudError, match="only PCD"):
        read_pcd_viewpoint(ply)
    bad = tmp_path / "bad_view.pcd"
    header = _pcd_header(MIXED_FIELDS, 1, "ascii").replace(
        b"VIEWPOINT 0 0 0 1 0 0 0", b"VIEWPOINT 0 0"
    )
    bad.write_bytes(header + b"1 2 3 4 0 0 0 0 0\n")
    with pytest.raises(PointCloudError, match="VIEWPOINT needs 7"):
        read_pcd_viewpoint(bad)
    with pytest.raises(PointCloudError, match="no such file"):
        read_pcd_viewpoint(tmp_path / "absent.pcd")
