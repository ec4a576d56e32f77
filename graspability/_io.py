"""Load a terrain point cloud (``.pcd``, ``.ply``, ``.xyz``, ``.csv``) as an (N, 3) float32 array.

PCD and PLY are parsed here with numpy rather than through open3d, because ``import open3d``
alone costs about a second of the 2 s budget of ``limbero score``. Only x, y and z are kept;
every other field (intensity, normals, colour, padding) is skipped by byte offset. Points with
a NaN or infinite coordinate are dropped, as the reference does after its voxel filter. Every
bad input raises :class:`PointCloudError` with one line that names the file and the reason.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path

import lzf  # python-neo-lzf: liblzf's C decoder for binary_compressed PCD
import numpy as np
from numpy.typing import ArrayLike

logger = logging.getLogger(__name__)

SUPPORTED_EXTENSIONS: tuple[str, ...] = (".pcd", ".ply", ".xyz", ".csv")

# A PCD header is a dozen short lines; this is far more than any real one needs.
_HEADER_BYTES = 64 * 1024

# Relative size of the second principal spread below which a cloud counts as a line.
_COLLINEAR_RATIO = 1e-6

_PCD_TYPES: dict[tuple[str, int], str] = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
}

_PLY_TYPES: dict[str, str] = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


class PointCloudError(ValueError):
    """A point cloud that cannot be used as terrain; ``str()`` is one line: ``<file>: <reason>``."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = " ".join(reason.split())  # one line, whatever the cause said
        super().__init__(f"{self.path}: {self.reason}")

    def __reduce__(self) -> tuple[type[PointCloudError], tuple[str, str]]:
        # Rebuild from (path, reason) so the error survives a worker process (pickle).
        return (type(self), (self.path, self.reason))


def load_point_cloud(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a terrain scan and return its finite points.

    Parameters
    ----------
    path
        A ``.pcd`` (DATA ascii, binary or binary_compressed), ``.ply`` (ascii or binary),
        ``.xyz`` (whitespace-separated) or ``.csv`` (comma-separated, optional header row
        naming ``x,y,z``) file. Coordinates are in the file's own frame and units (metres).

    Returns
    -------
    numpy.ndarray
        (N, 3) float32 x, y, z in file order, with non-finite points removed.

    Raises
    ------
    PointCloudError
        Missing, unreadable, unknown extension, empty, no points, truncated or corrupt data,
        all points non-finite, a single point, identical or too few distinct points
        (planar-degenerate), or collinear points.
    """
    file = Path(path)
    if not file.exists():
        raise PointCloudError(file, "no such file")
    if file.is_dir():
        raise PointCloudError(file, "is a directory, not a point-cloud file")
    extension = file.suffix.lower()
    if extension not in SUPPORTED_EXTENSIONS:
        shown = extension or "no extension"
        raise PointCloudError(
            file, f"unknown extension '{shown}' (supported: {', '.join(SUPPORTED_EXTENSIONS)})"
        )
    try:
        raw = file.read_bytes()
    except OSError as exc:
        raise PointCloudError(file, f"cannot read: {exc.strerror or exc}") from exc
    if not raw:
        raise PointCloudError(file, "file is empty (0 bytes)")

    if extension == ".pcd":
        points = _parse_pcd(file, raw)
    elif extension == ".ply":
        points = _parse_ply(file, raw)
    else:
        points = _parse_text(file, raw, delimiter="," if extension == ".csv" else None)

    if len(points) == 0:
        raise PointCloudError(file, "contains no points")
    finite = np.isfinite(points).all(axis=1)
    dropped = int(len(points) - np.count_nonzero(finite))
    if dropped == len(points):
        raise PointCloudError(file, f"all {len(points)} points are NaN or infinite")
    if dropped:
        logger.debug("%s: dropped %d of %d non-finite points", file, dropped, len(points))
        points = points[finite]
    points = np.ascontiguousarray(points, dtype=np.float32)
    _check_spans_a_plane(file, points)
    logger.debug("%s: loaded %d points", file, len(points))
    return points


def _check_spans_a_plane(file: Path, points: np.ndarray) -> None:
    """Raise unless the points span a plane (3 or more distinct, non-collinear points)."""
    if len(points) == 1:
        raise PointCloudError(file, "has a single point; a terrain needs a surface")
    centred = points.astype(np.float64) - points.mean(axis=0, dtype=np.float64)
    spreads = np.sqrt(np.maximum(np.linalg.eigvalsh(centred.T @ centred), 0.0))[::-1]
    if spreads[0] > 0.0 and spreads[1] > _COLLINEAR_RATIO * spreads[0]:
        return
    distinct = len(np.unique(points, axis=0))
    if distinct == 1:
        raise PointCloudError(
            file, f"all {len(points)} points are identical (planar-degenerate: no plane fits)"
        )
    if distinct == 2:
        raise PointCloudError(
            file,
            f"has only 2 distinct points among {len(points)} (planar-degenerate: a plane needs "
            "3 non-collinear points)",
        )
    raise PointCloudError(
        file, f"all {len(points)} points are collinear (planar-degenerate: no plane fits)"
    )


# --------------------------------------------------------------------------------------- PCD


@dataclass(frozen=True)
class _PcdHeader:
    """The parsed PCD header: one entry per field, and where the data starts (bytes)."""

    names: tuple[str, ...]
    sizes: tuple[int, ...]
    types: tuple[str, ...]
    counts: tuple[int, ...]
    points: int
    data: str
    data_offset: int
    viewpoint: tuple[str, ...] = ()
    """The VIEWPOINT values as written (tx ty tz qw qx qy qz); parsed only when asked for."""

    @property
    def point_step(self) -> int:
        """Bytes per point in the interleaved (``binary``) layout."""
        return sum(s * c for s, c in zip(self.sizes, self.counts, strict=True))

    def column(self, name: str) -> int:
        """Index of ``name``'s first value among the flattened per-point values."""
        index = self.names.index(name)
        return sum(self.counts[:index])

    def byte_offset(self, name: str) -> int:
        """Byte offset of ``name`` within one interleaved point."""
        index = self.names.index(name)
        return sum(s * c for s, c in zip(self.sizes[:index], self.counts[:index], strict=True))

    def numpy_type(self, name: str) -> np.dtype:
        """Little-endian numpy dtype of one value of ``name``."""
        index = self.names.index(name)
        return np.dtype("<" + _PCD_TYPES[(self.types[index], self.sizes[index])])


def _parse_pcd(file: Path, raw: bytes) -> np.ndarray:
    header = _parse_pcd_header(file, raw)
    if header.points == 0:
        raise PointCloudError(file, "contains no points (header only, POINTS 0)")
    body = memoryview(raw)[header.data_offset :]
    if header.data == "ascii":
        return _pcd_ascii(file, header, bytes(body))
    if header.data == "binary":
        return _pcd_binary(file, header, body)
    return _pcd_binary_compressed(file, header, body)


def _parse_pcd_header(file: Path, raw: bytes) -> _PcdHeader:
    """Parse the text header up to and including the ``DATA`` line."""
    fields: dict[str, list[str]] = {}
    offset = 0
    data_kind = None
    while offset < len(raw):
        end = raw.find(b"\n", offset)
        line_end = len(raw) if end < 0 else end
        line = raw[offset:line_end].decode("ascii", errors="replace").strip()
        offset = line_end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        key = key.upper()
        if key == "DATA":
            data_kind = values[0].lower() if values else ""
            break
        fields[key] = values
        if len(fields) > 20:
            break
    if data_kind is None:
        raise PointCloudError(file, "PCD header has no DATA line (not a PCD file, or cut short)")
    if data_kind not in {"ascii", "binary", "binary_compressed"}:
        raise PointCloudError(
            file, f"unknown PCD DATA '{data_kind}' (expected ascii, binary or binary_compressed)"
        )
    names = tuple(fields.get("FIELDS", []))
    if not names:
        raise PointCloudError(file, "PCD header has no FIELDS line")
    for axis in ("x", "y", "z"):
        if axis not in names:
            raise PointCloudError(file, f"PCD has no '{axis}' field (fields: {' '.join(names)})")
    try:
        sizes = tuple(int(v) for v in fields.get("SIZE", []))
        counts = tuple(int(v) for v in fields.get("COUNT", ["1"] * len(names)))
        types = tuple(v.upper() for v in fields.get("TYPE", []))
        width = int(fields["WIDTH"][0]) if "WIDTH" in fields else None
        height = int(fields["HEIGHT"][0]) if "HEIGHT" in fields else 1
        points = int(fields["POINTS"][0]) if "POINTS" in fields else None
    except (ValueError, IndexError) as exc:
        raise PointCloudError(file, f"PCD header has a malformed number: {exc}") from exc
    if not (len(sizes) == len(types) == len(counts) == len(names)):
        raise PointCloudError(
            file,
            f"PCD header lists {len(names)} FIELDS but {len(sizes)} SIZE, {len(types)} TYPE "
            f"and {len(counts)} COUNT entries",
        )
    for name, type_, size, count in zip(names, types, sizes, counts, strict=True):
        if (type_, size) not in _PCD_TYPES:
            raise PointCloudError(
                file, f"PCD field '{name}' has unsupported TYPE {type_} SIZE {size}"
            )
        if count < 1:
            raise PointCloudError(file, f"PCD field '{name}' has COUNT {count}")
    if points is None:
        if width is None:
            raise PointCloudError(file, "PCD header has neither POINTS nor WIDTH")
        points = width * height
    elif width is not None and width * height != points:
        raise PointCloudError(
            file, f"PCD header says POINTS {points} but WIDTH × HEIGHT = {width} × {height}"
        )
    if points < 0:
        raise PointCloudError(file, f"PCD header says POINTS {points}")
    viewpoint = tuple(fields.get("VIEWPOINT", ["0", "0", "0", "1", "0", "0", "0"]))
    return _PcdHeader(
        names, sizes, types, counts, points, data_kind, min(offset, len(raw)), viewpoint
    )


def _pcd_ascii(file: Path, header: _PcdHeader, body: bytes) -> np.ndarray:
    rows = [line for line in body.decode("ascii", errors="replace").splitlines() if line.strip()]
    if len(rows) < header.points:
        raise PointCloudError(
            file, f"truncated: {len(rows)} ascii rows, header says POINTS {header.points}"
        )
    if len(rows) > header.points:
        logger.debug("%s: ignoring %d rows past POINTS", file, len(rows) - header.points)
    columns = [header.column(axis) for axis in ("x", "y", "z")]
    try:
        values = np.loadtxt(rows[: header.points], dtype=np.float64, usecols=columns, ndmin=2)
    except ValueError as exc:
        raise PointCloudError(file, f"malformed ascii data: {exc}") from exc
    return values.astype(np.float32)


def _xyz_dtype(header: _PcdHeader, offsets: list[int], itemsize: int) -> np.dtype:
    return np.dtype(
        {
            "names": ["x", "y", "z"],
            "formats": [header.numpy_type(axis) for axis in ("x", "y", "z")],
            "offsets": offsets,
            "itemsize": itemsize,
        }
    )


def _stack_xyz(record: np.ndarray) -> np.ndarray:
    out = np.empty((len(record), 3), dtype=np.float32)
    for column, axis in enumerate(("x", "y", "z")):
        out[:, column] = record[axis]
    return out


def _pcd_binary(file: Path, header: _PcdHeader, body: memoryview) -> np.ndarray:
    step = header.point_step
    needed = header.points * step
    if len(body) < needed:
        raise PointCloudError(
            file,
            f"truncated: {len(body)} data bytes, POINTS {header.points} × {step} bytes "
            f"needs {needed}",
        )
    offsets = [header.byte_offset(axis) for axis in ("x", "y", "z")]
    record = np.frombuffer(body, dtype=_xyz_dtype(header, offsets, step), count=header.points)
    return _stack_xyz(record)


def _pcd_binary_compressed(file: Path, header: _PcdHeader, body: memoryview) -> np.ndarray:
    if len(body) < 8:
        raise PointCloudError(
            file,
            f"truncated: binary_compressed data is {len(body)} bytes, needs an 8-byte size header",
        )
    compressed_size, uncompressed_size = (int(v) for v in np.frombuffer(body, "<u4", count=2))
    expected = header.points * header.point_step
    if uncompressed_size != expected:
        raise PointCloudError(
            file,
            f"corrupt binary_compressed sizes: uncompressed size {uncompressed_size} bytes, "
            f"POINTS {header.points} × {header.point_step} bytes needs {expected}",
        )
    if compressed_size == 0 or len(body) - 8 < compressed_size:
        raise PointCloudError(
            file,
            f"truncated or corrupt binary_compressed data: compressed size says "
            f"{compressed_size} bytes, the file holds {len(body) - 8}",
        )
    try:
        unpacked = lzf.decompress(bytes(body[8 : 8 + compressed_size]), uncompressed_size)
    except ValueError as exc:
        raise PointCloudError(file, f"corrupt binary_compressed data: {exc}") from exc
    if unpacked is None or len(unpacked) != uncompressed_size:
        got = "more" if unpacked is None else str(len(unpacked))
        raise PointCloudError(
            file,
            f"corrupt binary_compressed data: decompressed to {got} bytes, "
            f"expected {uncompressed_size}",
        )
    # Column-major: all points' values of field 0, then of field 1, and so on.
    out = np.empty((header.points, 3), dtype=np.float32)
    for column, axis in enumerate(("x", "y", "z")):
        start = header.points * header.byte_offset(axis)
        out[:, column] = np.frombuffer(
            unpacked, dtype=header.numpy_type(axis), count=header.points, offset=start
        )
    return out


def read_pcd_viewpoint(path: str | os.PathLike[str]) -> np.ndarray:
    """(3,) float64 sensor position from a PCD's ``VIEWPOINT`` line, file frame, metres.

    PCL's default (no line) is the origin. Scans in a sensor frame have the sensor there; our
    synthetic field is in W and names its virtual scanner here, so a plane fit can orient its
    normal toward the sensor as the reference does. Reads only the header.

    Raises
    ------
    PointCloudError
        Missing file, not a ``.pcd``, or a malformed header.
    """
    file = Path(path)
    if not file.is_file():
        raise PointCloudError(file, "no such file")
    if file.suffix.lower() != ".pcd":
        raise PointCloudError(file, "only PCD files carry a VIEWPOINT")
    with file.open("rb") as stream:
        head = stream.read(_HEADER_BYTES)
    values = _parse_pcd_header(file, head).viewpoint
    try:
        pose = np.array([float(v) for v in values], dtype=np.float64)
    except ValueError as exc:
        raise PointCloudError(file, f"PCD VIEWPOINT is not numeric: {exc}") from exc
    if pose.shape != (7,) or not np.isfinite(pose).all():
        raise PointCloudError(file, f"PCD VIEWPOINT needs 7 finite numbers, got {len(values)}")
    return pose[:3]


# --------------------------------------------------------------------------------------- PLY


_PLY_ELEMENT = re.compile(r"^element\s+(\S+)\s+(\d+)\s*$")


def _parse_ply(file: Path, raw: bytes) -> np.ndarray:
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise PointCloudError(file, "not a PLY file (no 'ply' magic or no end_header)")
    newline = raw.find(b"\n", end)
    data_offset = len(raw) if newline < 0 else newline + 1
    lines = raw[:end].decode("ascii", errors="replace").splitlines()
    data_format = ""
    elements: list[tuple[str, int, list[tuple[str, str]]]] = []
    has_lists: set[str] = set()
    for line in lines[1:]:
        parts = line.split()
        if not parts or parts[0] in {"comment", "obj_info"}:
            continue
        if parts[0] == "format" and len(parts) >= 2:
            data_format = parts[1]
        elif parts[0] == "element":
            match = _PLY_ELEMENT.match(line.strip())
            if not match:
                raise PointCloudError(file, f"malformed PLY header line '{line.strip()}'")
            elements.append((match.group(1), int(match.group(2)), []))
        elif parts[0] == "property" and elements:
            if len(parts) >= 2 and parts[1] == "list":
                has_lists.add(elements[-1][0])
                elements[-1][2].append(("list", parts[-1]))
            elif len(parts) == 3:
                elements[-1][2].append((parts[1], parts[2]))
    vertices = next((e for e in elements if e[0] == "vertex"), None)
    if vertices is None:
        raise PointCloudError(file, "PLY has no vertex element")
    name, count, properties = vertices
    names = [p[1] for p in properties]
    for axis in ("x", "y", "z"):
        if axis not in names:
            raise PointCloudError(file, f"PLY vertex has no '{axis}' property")
    if count == 0:
        raise PointCloudError(file, "contains no points (PLY vertex count 0)")
    if "vertex" in has_lists or elements[0][0] != "vertex":
        # Rare layouts (vertex after other elements, or list properties on vertices).
        return _ply_via_open3d(file, count)
    body = memoryview(raw)[data_offset:]
    if data_format == "ascii":
        text = bytes(body).decode("ascii", errors="replace")
        rows = [r for r in text.splitlines() if r.strip()]
        if len(rows) < count:
            raise PointCloudError(
                file, f"truncated: {len(rows)} ascii rows, PLY says {count} vertices"
            )
        columns = [names.index(axis) for axis in ("x", "y", "z")]
        try:
            values = np.loadtxt(rows[:count], dtype=np.float64, usecols=columns, ndmin=2)
        except ValueError as exc:
            raise PointCloudError(file, f"malformed ascii data: {exc}") from exc
        return values.astype(np.float32)
    if data_format not in {"binary_little_endian", "binary_big_endian"}:
        raise PointCloudError(file, f"unknown PLY format '{data_format}'")
    order = "<" if data_format == "binary_little_endian" else ">"
    try:
        dtype = np.dtype([(f"p{i}", order + _PLY_TYPES[t]) for i, (t, _) in enumerate(properties)])
    except KeyError as exc:
        raise PointCloudError(file, f"PLY vertex property has unknown type {exc}") from exc
    needed = count * dtype.itemsize
    if len(body) < needed:
        raise PointCloudError(
            file,
            f"truncated: {len(body)} data bytes, {count} vertices × {dtype.itemsize} bytes "
            f"needs {needed}",
        )
    record = np.frombuffer(body, dtype=dtype, count=count)
    out = np.empty((count, 3), dtype=np.float32)
    for column, axis in enumerate(("x", "y", "z")):
        out[:, column] = record[f"p{names.index(axis)}"]
    return out


def _ply_via_open3d(file: Path, count: int) -> np.ndarray:
    import open3d as o3d  # noqa: PLC0415 (slow import: only for PLY layouts the numpy reader skips)

    cloud = o3d.io.read_point_cloud(file, remove_nan_points=False, remove_infinite_points=False)
    points = np.asarray(cloud.points, dtype=np.float32)
    if len(points) != count:
        raise PointCloudError(
            file, f"truncated or unreadable: read {len(points)} of {count} vertices"
        )
    return points


# ------------------------------------------------------------------------------ XYZ and CSV


def _parse_text(file: Path, raw: bytes, delimiter: str | None) -> np.ndarray:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PointCloudError(file, f"not a text file ({exc.reason} at byte {exc.start})") from exc
    rows = [r for r in text.splitlines() if r.strip() and not r.lstrip().startswith("#")]
    if not rows:
        raise PointCloudError(file, "contains no points (no data rows)")
    columns = [0, 1, 2]
    first = [t.strip().strip("\"'").lower() for t in rows[0].split(delimiter)]
    if any(_is_name(token) for token in first):
        missing = [axis for axis in ("x", "y", "z") if axis not in first]
        if missing:
            raise PointCloudError(
                file, f"header row '{rows[0].strip()}' names no {'/'.join(missing)} column"
            )
        columns = [first.index(axis) for axis in ("x", "y", "z")]
        rows = rows[1:]
        if not rows:
            raise PointCloudError(file, "contains no points (header row only)")
    try:
        values = np.loadtxt(rows, dtype=np.float64, delimiter=delimiter, usecols=columns, ndmin=2)
    except ValueError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else "unparsable row"
        raise PointCloudError(file, f"malformed data (need x y z per row): {reason}") from exc
    return values.astype(np.float32)


def _is_name(token: str) -> bool:
    """True for a column name such as ``x`` (not a number, ``nan`` or ``inf``)."""
    try:
        float(token)
    except ValueError:
        return True
    return False


# ------------------------------------------------------------------------------------ writing


def write_pcd(
    points: np.ndarray,
    path: str | os.PathLike[str],
    *,
    viewpoint_m: ArrayLike | None = None,
) -> Path:
    """Write (N, 3) points as a ``DATA binary`` PCD with fields ``x y z`` (float32).

    ``viewpoint_m`` (3,), the sensor position in the points' frame, goes into the
    ``VIEWPOINT`` line (identity orientation); by default the origin, as PCL writes it.

    The file appears whole or not at all: it is written next to ``path`` and renamed into
    place, so a failed write never leaves a half file that a later load would call truncated.

    Raises
    ------
    ValueError
        ``points`` is not a non-empty (N, 3) array of finite values.
    OSError
        The file cannot be written.
    """
    array = np.asarray(points)
    if array.ndim != 2 or array.shape[1] != 3 or len(array) == 0:
        raise ValueError(f"points must be a non-empty (N, 3) array, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError("points must be finite (no NaN or inf)")
    xyz = np.ascontiguousarray(array, dtype="<f4")
    origin = np.zeros(3) if viewpoint_m is None else np.asarray(viewpoint_m, dtype=np.float64)
    if origin.shape != (3,) or not np.isfinite(origin).all():
        raise ValueError(f"viewpoint_m must be 3 finite numbers, got {viewpoint_m!r}")
    viewpoint = " ".join(repr(float(v)) for v in origin)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n"
        f"TYPE F F F\nCOUNT 1 1 1\nWIDTH {len(xyz)}\nHEIGHT 1\nVIEWPOINT {viewpoint} 1 0 0 0\n"
        f"POINTS {len(xyz)}\nDATA binary\n"
    ).encode("ascii")
    target = Path(path)
    partial = target.with_name(f".{target.name}.{os.getpid()}.partial")
    try:
        with partial.open("wb") as stream:
            stream.write(header)
            stream.write(xyz.tobytes())
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)
    logger.debug("%s: wrote %d points", target, len(xyz))
    return target
