"""The project's own rocky test field: pumice-like rocks on an inclined wall, scanned by a LiDAR.

The shared scans have no licence, so the demo, ``limbero score`` without a file and the tests
need terrain of our own. This one imitates the paper's field: rough, irregular rocks of a few
centimetres to about 15 cm, some half-buried, some convex enough for a 62 mm palm, spread on a
1.5 m × 1 m wall (any size from 0.2 m to 20 m a side: a 3 m tall one for a 2 m climb). It is
"scanned" by casting rays (open3d ``RaycastingScene``) from one viewpoint
out along the wall normal, so it has the shadows behind rocks, the falling density with range
and the range noise of a real scan.

Hold density (seeds 0-2, 60°, the LIMBERO gripper at the reference threshold): about 115 rocks
per m² covering 30 % of the wall (as many as fit at that spacing), three quarters of them
hand-sized (6-11 cm); 8-10 % of the scored candidates are graspable, and a point of the wall
lies a median 2.2-2.5 cm (90th
percentile 4.5-5.6 cm) from the nearest graspable point, so every foot of the nominal start
stance (0.55 m square, centred on the origin) has a graspable hold within a few centimetres and
each step finds several within reach. (The first version packed rocks at 40 % cover: 17-26
graspable clusters per m², a median 6-8 cm to the nearest hold and 14-23 cm holes, one under
limb_3's start foot.)

Frames: the rocks are built in the wall frame (s along world x, t up-slope along
``u = (0, cos a, sin a)``, h out of the wall along ``n = (0, -sin a, cos a)``, metres) and the
points are returned in the world frame W of ``docs/architecture.md``.
"""

from __future__ import annotations

import logging
import math
import sys
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ._field_cache import cache_key, cached_points
from ._wall import WallFrame

logger = logging.getLogger(__name__)

# Share of the wall's area under rocks (plan view), how close neighbours may sit (fraction of
# the sum of their mean radii) and their in-plane diameters (m) by share of the population.
# Stones spread apart on a board, as on the paper's field, not packed: a rock standing free
# leaves room for the spines around its top, so most hand-sized ones are graspable, whereas
# packed rocks (the first version: 40 % cover, neighbours nestling) hid each other's flanks
# and left 26 graspable clusters per m² with holes of 14-18 cm between them.
_ROCK_COVER = 0.32
_TOUCH = 1.42
_PLACEMENT_ATTEMPTS = 20_000  # per 1.5 m² of wall
_SQUARENESS = (2.0, 3.2)
_DIAMETER_CLASSES_M: tuple[tuple[float, float, float], ...] = (
    (0.12, 0.030, 0.060),  # pebbles and knobs
    (0.76, 0.060, 0.110),  # hand-sized, the graspable kind for the 62 mm palm
    (0.12, 0.110, 0.155),  # big boulders
)
_GROUND_SPACING_M = 0.01
_GROUND_ROUGHNESS_M = 0.0008
_ICOSPHERE_SUBDIVISIONS = 4
# Angular step of the scan grid (rad) from the default distance; 0.13° gives ~130 k points over
# the default field. A farther scanner (a bigger field) steps finer, so the density on the wall
# stays about the same.
_SCAN_STEP_RAD = math.radians(0.13)
_DEFAULT_WIDTH_M, _DEFAULT_HEIGHT_M, _DEFAULT_SENSOR_M = 1.5, 1.0, 1.35


def default_sensor_distance(width_m: float, height_m: float) -> float:
    """Scanner distance [m] from the wall for a field of this size: 1.35 m for the default
    1.5 m x 1 m, farther in proportion for a bigger field, so it sees the whole field at
    about the same angles (a 3 m tall wall: 4.05 m)."""
    scale = max(1.0, width_m / _DEFAULT_WIDTH_M, height_m / _DEFAULT_HEIGHT_M)
    return _DEFAULT_SENSOR_M * scale


@dataclass(frozen=True)
class _Rock:
    """One rock in the wall frame: centre (m), semi-axes (m), yaw about n (rad), shape seed.

    ``squareness`` is the exponent p of the side profile ``rho^p + |z|^p = 1``: 2 is an
    ellipsoid, larger values give the steeper flanks and fuller tops of real pumice blocks.
    """

    centre_wall: tuple[float, float, float]
    semi_axes_m: tuple[float, float, float]
    yaw_rad: float
    squareness: float
    shape_seed: int


def wall_rotation(incline_deg: float) -> np.ndarray:
    """(3, 3) rotation whose columns are the wall axes x, u (up-slope), n (outward) in W
    (:attr:`graspability.WallFrame.rotation`, the one owner of the wall frame)."""
    return WallFrame(incline_deg).rotation


def scan_origin_wall(width_m: float, height_m: float, sensor_distance_m: float) -> np.ndarray:
    """Where the virtual LiDAR sits, in the wall frame (s, t, h) in metres.

    A little left of and below the field centre, ``sensor_distance_m`` out along the normal,
    like a scanner on a tripod in front of the wall: the shadows fall up-slope and to the right.
    """
    return np.array([-0.07 * width_m, -0.25 * height_m, sensor_distance_m])


def synthetic_scan_origin(
    incline_deg: float = 60.0,
    *,
    width_m: float = 1.5,
    height_m: float = 1.0,
    sensor_distance_m: float | None = None,
) -> np.ndarray:
    """(3,) float64 position of the field's virtual scanner in the world frame W, metres.

    The field's points are in W, where the reference's rule "the plane normal points back to
    the origin (the sensor)" does not hold: the wall passes through W's origin. Scoring the
    cloud relative to this point (``points - origin``, a sensor-frame scan) restores it;
    ``limbero terrain synth`` also writes it as the PCD ``VIEWPOINT``. ``sensor_distance_m``
    None is :func:`default_sensor_distance`.
    """
    if sensor_distance_m is None:
        _check_arguments(incline_deg, width_m, height_m, 1.0, 0.0)
        sensor_distance_m = default_sensor_distance(width_m, height_m)
    _check_arguments(incline_deg, width_m, height_m, sensor_distance_m, 0.0)
    return wall_rotation(incline_deg) @ scan_origin_wall(width_m, height_m, sensor_distance_m)


def synthetic_test_field(
    seed: int = 0,
    incline_deg: float = 60.0,
    *,
    width_m: float = 1.5,
    height_m: float = 1.0,
    sensor_distance_m: float | None = None,
    range_noise_m: float = 0.002,
    use_cache: bool = True,
) -> np.ndarray:
    """Generate the rocky test field as a LiDAR would see it (or read it from the disk cache of
    ``_field_cache``, which holds the same bytes: ``use_cache=False`` always builds).

    Parameters
    ----------
    seed
        Seed of every random choice; the same seed gives the same array, byte for byte.
    incline_deg
        Wall incline in degrees from horizontal, 0 (floor) to 90 (vertical wall).
    width_m, height_m
        Field extent in metres along world x and up-slope (0.2..20 m); the field is centred
        on the origin. A 3 m tall wall (``height_m=3``) is what a 2 m climb needs.
    sensor_distance_m
        Distance of the viewpoint from the wall plane along its normal (m); None is
        :func:`default_sensor_distance` (1.35 m for the default size).
    range_noise_m
        Standard deviation of the Gaussian range noise along each ray (m).

    Returns
    -------
    numpy.ndarray
        (N, 3) float32 points in the world frame W, in scan order; N is about 80-150 k for
        the defaults, about 90 k per m² of field.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if sensor_distance_m is None:
        _check_arguments(incline_deg, width_m, height_m, 1.0, range_noise_m)
        sensor_distance_m = default_sensor_distance(width_m, height_m)
    _check_arguments(incline_deg, width_m, height_m, sensor_distance_m, range_noise_m)
    arguments = (int(seed), float(incline_deg), float(width_m), float(height_m),
                 float(sensor_distance_m), float(range_noise_m))
    if not use_cache:
        return _build_test_field(arguments)
    key = cache_key(sys.modules[__name__], "synthetic_test_field", arguments)
    return cached_points(key, lambda: _build_test_field(arguments))


def _build_test_field(arguments: tuple[int, float, float, float, float, float]) -> np.ndarray:
    """The field for (seed, incline, width, height, sensor distance, range noise), built."""
    seed, incline_deg, width_m, height_m, sensor_distance_m, range_noise_m = arguments
    rng = np.random.default_rng(seed)
    rocks = _scatter_rocks(rng, width_m, height_m)
    vertices, triangles = _field_mesh(rng, rocks, width_m, height_m)
    origin = scan_origin_wall(width_m, height_m, sensor_distance_m)
    points_wall = _lidar_scan(
        rng,
        vertices,
        triangles,
        origin,
        width_m=width_m,
        height_m=height_m,
        range_noise_m=range_noise_m,
    )
    points_world = points_wall @ wall_rotation(incline_deg).T
    logger.debug(
        "synthetic field seed %d: %d rocks, %d triangles, %d points",
        seed,
        len(rocks),
        len(triangles),
        len(points_world),
    )
    return np.ascontiguousarray(points_world, dtype=np.float32)


def _check_arguments(
    incline_deg: float,
    width_m: float,
    height_m: float,
    sensor_distance_m: float,
    range_noise_m: float,
) -> None:
    if not (math.isfinite(incline_deg) and 0.0 <= incline_deg <= 90.0):
        raise ValueError(f"incline_deg must be within 0..90 degrees, got {incline_deg}")
    for name, value, low, high in (
        ("width_m", width_m, 0.2, 20.0),
        ("height_m", height_m, 0.2, 20.0),
        ("sensor_distance_m", sensor_distance_m, 0.3, 20.0),
    ):
        if not (math.isfinite(value) and low <= value <= high):
            raise ValueError(f"{name} must be within {low}..{high} m, got {value}")
    if not (math.isfinite(range_noise_m) and 0.0 <= range_noise_m <= 0.05):
        raise ValueError(f"range_noise_m must be within 0..0.05 m, got {range_noise_m}")


def _scatter_rocks(rng: np.random.Generator, width_m: float, height_m: float) -> list[_Rock]:
    """Place rocks until they cover ``_ROCK_COVER`` of the wall, without heavy overlap.

    Rejection sampling on in-plane discs of the rocks' mean radius: neighbours may touch and
    nestle a little, never sit inside each other.
    """
    target_area = _ROCK_COVER * width_m * height_m
    # With the spacing the cover saturates near 30 % before the target: the attempts, in
    # proportion to the area, set the density (the same per m² on a bigger wall).
    attempts = int(_PLACEMENT_ATTEMPTS * max(1.0, width_m * height_m / 1.5))
    shares = np.array([c[0] for c in _DIAMETER_CLASSES_M])
    rocks: list[_Rock] = []
    placed = np.empty((0, 3))  # s, t, mean in-plane radius
    covered = 0.0
    for _ in range(attempts):
        if covered >= target_area:
            break
        _, low, high = _DIAMETER_CLASSES_M[int(rng.choice(len(shares), p=shares))]
        a = 0.5 * float(rng.uniform(low, high))
        b = a * float(rng.uniform(0.6, 1.0))  # elongated in plan
        s = float(rng.uniform(-0.5 * width_m, 0.5 * width_m))
        t = float(rng.uniform(-0.5 * height_m, 0.5 * height_m))
        radius = 0.5 * (a + b)
        gaps = np.hypot(placed[:, 0] - s, placed[:, 1] - t) - _TOUCH * (placed[:, 2] + radius)
        if np.any(gaps < 0.0):
            continue
        c = a * float(rng.uniform(0.45, 0.85))  # height semi-axis: flat slabs to round knobs
        burial = float(rng.uniform(0.0, 0.55))  # 0: resting on its belly, 0.55: half-buried
        rocks.append(
            _Rock(
                centre_wall=(s, t, c * (0.75 - 1.35 * burial)),
                semi_axes_m=(a, b, c),
                yaw_rad=float(rng.uniform(0.0, math.pi)),
                squareness=float(rng.uniform(*_SQUARENESS)),
                shape_seed=int(rng.integers(0, 2**31 - 1)),
            )
        )
        placed = np.vstack([placed, [s, t, radius]])
        covered += math.pi * a * b
    return rocks


@lru_cache(maxsize=1)
def _unit_icosphere() -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 unit vertices and (F, 3) int triangles of a subdivided icosahedron."""
    import open3d as o3d  # noqa: PLC0415 (a second's import, paid only when a field is built)

    mesh = o3d.geometry.TriangleMesh.create_icosahedron(1.0)
    mesh = mesh.subdivide_midpoint(number_of_iterations=_ICOSPHERE_SUBDIVISIONS)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    vertices /= np.linalg.norm(vertices, axis=1, keepdims=True)
    triangles = np.asarray(mesh.triangles, dtype=np.int64)
    vertices.setflags(write=False)  # cached and shared by every rock
    triangles.setflags(write=False)
    return vertices, triangles


def _radial_relief(directions: np.ndarray, rng: np.random.Generator, radius_m: float) -> np.ndarray:
    """Relative radius (≈1) per unit direction: a lumpy outline plus pumice-like pitting.

    Sums of random plane waves over the sphere: a few long ones make the outline irregular,
    many short ones (amplitude falling with frequency) roughen the surface at the mm scale.
    """
    waves = 28
    axes = rng.normal(size=(waves, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    frequency = np.concatenate([rng.uniform(1.2, 3.0, 6), rng.uniform(6.0, 30.0, waves - 6)])
    phase = rng.uniform(0.0, 2.0 * math.pi, waves)
    amplitude = np.concatenate(
        [
            rng.uniform(0.05, 0.13, 6),  # lumps: 5-13 % of the radius
            # pits and ridges: ~0.4-1.5 mm whatever the rock's size
            rng.uniform(0.4e-3, 1.5e-3, waves - 6) / radius_m * (6.0 / frequency[6:]) ** 0.5,
        ]
    )
    relief = np.cos(directions @ axes.T * frequency + phase) @ amplitude
    return 1.0 + relief


def _rock_mesh(rock: _Rock) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (wall frame, m) and triangles of one rock."""
    unit, triangles = _unit_icosphere()
    rng = np.random.default_rng(rock.shape_seed)
    a, b, c = rock.semi_axes_m
    radial = _radial_relief(unit, rng, min(a, b))
    p = rock.squareness
    rho = np.hypot(unit[:, 0], unit[:, 1])
    profile = (rho**p + np.abs(unit[:, 2]) ** p) ** (-1.0 / p)
    local = unit * (radial * profile)[:, None] * np.array([a, b, c])
    cos_y, sin_y = math.cos(rock.yaw_rad), math.sin(rock.yaw_rad)
    yaw = np.array([[cos_y, -sin_y, 0.0], [sin_y, cos_y, 0.0], [0.0, 0.0, 1.0]])
    return local @ yaw.T + np.array(rock.centre_wall), triangles


def _field_mesh(
    rng: np.random.Generator, rocks: list[_Rock], width_m: float, height_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """One triangle soup: a rough wall board (a little larger than the field) and the rocks."""
    margin = 0.05
    ns = int(math.ceil((width_m + 2 * margin) / _GROUND_SPACING_M)) + 1
    nt = int(math.ceil((height_m + 2 * margin) / _GROUND_SPACING_M)) + 1
    s = np.linspace(-0.5 * width_m - margin, 0.5 * width_m + margin, ns)
    t = np.linspace(-0.5 * height_m - margin, 0.5 * height_m + margin, nt)
    grid_s, grid_t = np.meshgrid(s, t, indexing="ij")
    grid_h = rng.uniform(-_GROUND_ROUGHNESS_M, _GROUND_ROUGHNESS_M, grid_s.shape)
    ground = np.column_stack([grid_s.ravel(), grid_t.ravel(), grid_h.ravel()])
    index = np.arange(ns * nt).reshape(ns, nt)
    corner = index[:-1, :-1].ravel()
    right, up, diagonal = corner + nt, corner + 1, corner + nt + 1
    ground_triangles = np.concatenate(
        [np.column_stack([corner, right, diagonal]), np.column_stack([corner, diagonal, up])]
    )
    vertex_blocks, triangle_blocks = [ground], [ground_triangles]
    offset = len(ground)
    for rock in rocks:
        vertices, triangles = _rock_mesh(rock)
        vertex_blocks.append(vertices)
        triangle_blocks.append(triangles + offset)
        offset += len(vertices)
    return np.concatenate(vertex_blocks), np.concatenate(triangle_blocks)


def _lidar_scan(
    rng: np.random.Generator,
    vertices_wall: np.ndarray,
    triangles: np.ndarray,
    origin_wall: np.ndarray,
    *,
    width_m: float,
    height_m: float,
    range_noise_m: float,
) -> np.ndarray:
    """Cast a jittered azimuth/elevation grid of rays and keep the hits inside the field.

    Equal angular steps make the point density fall with range and incidence, as on a real
    scanner; the first hit along each ray gives the occlusion (shadows behind rocks).
    """
    import open3d as o3d  # noqa: PLC0415 (a second's import, paid only when a field is built)

    # The field's outline, sampled densely: its angular extent is not set by the corners alone.
    edge = np.linspace(-0.5, 0.5, 65)
    outline = np.concatenate(
        [
            np.column_stack([edge * width_m, np.full_like(edge, side * height_m / 2)])
            for side in (-1, 1)
        ]
        + [
            np.column_stack([np.full_like(edge, side * width_m / 2), edge * height_m])
            for side in (-1, 1)
        ]
    )
    rel = np.column_stack([outline, np.zeros(len(outline))]) - origin_wall
    azimuth = np.arctan2(rel[:, 0], -rel[:, 2])
    elevation = np.arctan2(rel[:, 1], np.hypot(rel[:, 0], rel[:, 2]))
    step = _SCAN_STEP_RAD * min(1.0, _DEFAULT_SENSOR_M / float(origin_wall[2]))
    az = np.arange(azimuth.min(), azimuth.max() + step, step)
    el = np.arange(elevation.min(), elevation.max() + step, step)
    grid_az, grid_el = np.meshgrid(az, el, indexing="ij")
    grid_az = grid_az.ravel() + rng.uniform(-0.5, 0.5, grid_az.size) * step
    grid_el = grid_el.ravel() + rng.uniform(-0.5, 0.5, grid_el.size) * step
    directions = np.column_stack(
        [
            np.sin(grid_az) * np.cos(grid_el),
            np.sin(grid_el),
            -np.cos(grid_az) * np.cos(grid_el),
        ]
    )
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(vertices_wall, dtype=np.float32)),
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(triangles, dtype=np.uint32)),
    )
    rays = np.hstack([np.broadcast_to(origin_wall, directions.shape), directions])
    hit_range = scene.cast_rays(o3d.core.Tensor.from_numpy(rays.astype(np.float32)))[
        "t_hit"
    ].numpy()
    hit = np.isfinite(hit_range)
    noisy_range = (
        hit_range[hit].astype(np.float64) + rng.normal(0.0, 1.0, hit.sum()) * range_noise_m
    )
    points = origin_wall + directions[hit] * noisy_range[:, None]
    inside = (np.abs(points[:, 0]) <= 0.5 * width_m) & (np.abs(points[:, 1]) <= 0.5 * height_m)
    return points[inside]
