"""synthetic_test_field: deterministic, in W on the wall, shadowed like a real scan."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from graspability import MatchingSettings, assess, load_gripper
from graspability._synth import (
    _scatter_rocks,
    scan_origin_wall,
    synthetic_scan_origin,
    synthetic_test_field,
    wall_rotation,
)

WIDTH_M, HEIGHT_M, SENSOR_M, NOISE_M = 1.5, 1.0, 1.35, 0.002


@pytest.fixture(scope="module")
def field() -> np.ndarray:
    """The default field (seed 0, 60°) in W."""
    return synthetic_test_field()


@pytest.fixture(scope="module")
def field_wall(field: np.ndarray) -> np.ndarray:
    """The default field in the wall frame: s along x, t up-slope, h along the outward normal."""
    return field.astype(np.float64) @ wall_rotation(60.0)


def test_shape_dtype_and_size(field: np.ndarray) -> None:
    assert field.dtype == np.float32 and field.ndim == 2 and field.shape[1] == 3
    assert 80_000 <= len(field) <= 150_000
    assert np.isfinite(field).all()


def test_same_seed_gives_identical_bytes(field: np.ndarray) -> None:
    # both built afresh (the disk cache would hand back the first build's bytes)
    built = synthetic_test_field(seed=0, incline_deg=60.0, use_cache=False)
    again = synthetic_test_field(seed=0, incline_deg=60.0, use_cache=False)
    assert again.tobytes() == built.tobytes() == field.tobytes()


def test_different_seeds_differ(field: np.ndarray) -> None:
    other = synthetic_test_field(seed=1)
    assert other.shape != field.shape or not np.array_equal(other, field)
    # Not a shifted copy: the rock layout differs, so the height profile does.
    heights_0 = np.sort(field.astype(np.float64) @ wall_rotation(60.0)[:, 2])
    heights_1 = np.sort(other.astype(np.float64) @ wall_rotation(60.0)[:, 2])
    assert abs(np.percentile(heights_0, 95) - np.percentile(heights_1, 95)) > 1e-4


def test_wall_rotation_matches_the_architecture_axes() -> None:
    a = math.radians(60.0)
    rotation = wall_rotation(60.0)
    np.testing.assert_allclose(rotation[:, 0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(rotation[:, 1], [0.0, math.cos(a), math.sin(a)])
    np.testing.assert_allclose(rotation[:, 2], [0.0, -math.sin(a), math.cos(a)])
    assert np.isclose(np.linalg.det(rotation), 1.0)


def test_points_lie_within_the_field_extent(field_wall: np.ndarray) -> None:
    assert np.abs(field_wall[:, 0]).max() <= WIDTH_M / 2
    assert np.abs(field_wall[:, 1]).max() <= HEIGHT_M / 2
    # ... and fill it: every 10 cm strip along both axes holds points.
    for axis, extent in ((0, WIDTH_M), (1, HEIGHT_M)):
        counts, _ = np.histogram(
            field_wall[:, axis], bins=int(extent / 0.1), range=(-extent / 2, extent / 2)
        )
        assert counts.min() > 1000


def test_rocks_stand_on_the_wall_plane_not_below_it(field_wall: np.ndarray) -> None:
    height = field_wall[:, 2]
    # Below the plane only by board roughness (< 1 mm) and range noise (a few sigma).
    assert height.min() > -(0.001 + 6 * NOISE_M)
    assert np.percentile(height, 1) > -0.005
    # The wall itself is the commonest surface; rocks rise up to ~15 cm above it.
    assert abs(np.median(height)) < 0.01
    assert 0.05 < height.max() < 0.17
    on_rocks = np.mean(height > 0.01)
    assert 0.15 < on_rocks < 0.8


def test_rock_sizes_span_a_few_cm_to_15_cm(field_wall: np.ndarray) -> None:
    """Connected blobs of points more than 5 mm above the wall, measured in plan."""
    cell = 0.004
    raised = field_wall[field_wall[:, 2] > 0.005]
    ij = np.floor((raised[:, :2] + [WIDTH_M / 2, HEIGHT_M / 2]) / cell).astype(int)
    grid = np.zeros((int(WIDTH_M / cell) + 1, int(HEIGHT_M / cell) + 1), bool)
    grid[ij[:, 0], ij[:, 1]] = True
    grid = ndimage.binary_closing(grid, iterations=2)
    labels, count = ndimage.label(grid)
    sizes = np.array(
        [max(sl[0].stop - sl[0].start, sl[1].stop - sl[1].start) * cell
         for sl in ndimage.find_objects(labels)]
    )  # fmt: skip
    rocks = sizes[sizes > 0.02]
    assert len(rocks) >= 30
    assert np.percentile(rocks, 10) < 0.06
    assert 0.05 < np.median(rocks) < 0.15  # touching neighbours merge, so no upper bound here
    # The layout itself: no rock wider than ~15 cm (plus its few-% lumps).
    layout = _scatter_rocks(np.random.default_rng(0), WIDTH_M, HEIGHT_M)
    diameters = np.array([2 * rock.semi_axes_m[0] for rock in layout])
    assert diameters.max() <= 0.155 and diameters.min() >= 0.03


def test_shadows_behind_rocks(field_wall: np.ndarray) -> None:
    """Empty patches of wall exist, and each lies behind a rock as seen from the scanner.

    A point P seen from the origin O shadows the wall where the ray O->P, extended, meets the
    plane h = 0. Empty cells covered by such projections of raised points are occlusions; holes
    from sparse sampling would be covered only as often as rocks and shadows cover the wall.
    """
    origin = scan_origin_wall(WIDTH_M, HEIGHT_M, SENSOR_M)
    cell, lo = 0.01, np.array([-0.73, -0.48])
    shape = (146, 96)

    def occupancy(xy: np.ndarray) -> np.ndarray:
        ij = np.floor((xy - lo) / cell).astype(int)
        keep = (ij >= 0).all(axis=1) & (ij < shape).all(axis=1)
        grid = np.zeros(shape, bool)
        grid[ij[keep, 0], ij[keep, 1]] = True
        return grid

    seen = occupancy(field_wall[:, :2])
    raised = field_wall[field_wall[:, 2] > 0.01]
    reach = origin[2] / (origin[2] - raised[:, 2])
    shadow = occupancy(origin[:2] + (raised[:, :2] - origin[:2]) * reach[:, None])
    empty = ~seen
    assert empty.mean() > 0.01  # at least 1 % of the wall has no return at 1 cm cells
    assert (empty & shadow).sum() >= 0.95 * empty.sum()
    # Shadows fall away from the scanner: they are mostly up-slope of it (t > sensor t).
    rows = np.nonzero(empty)[1] * cell + lo[1]
    assert np.mean(rows > origin[1]) > 0.7


def test_density_falls_with_range(field_wall: np.ndarray) -> None:
    """Bare-wall points per occupied cell, at the scanner's foot versus the far corner."""
    origin = scan_origin_wall(WIDTH_M, HEIGHT_M, SENSOR_M)
    ground = field_wall[np.abs(field_wall[:, 2]) < 0.005]

    def density(centre: np.ndarray) -> float:
        near = np.all(np.abs(ground[:, :2] - centre) < 0.1, axis=1)
        cells = np.unique(np.floor(ground[near, :2] / 0.01), axis=0)
        return near.sum() / len(cells)

    foot = density(origin[:2])
    far = density(np.array([WIDTH_M / 2 - 0.1, HEIGHT_M / 2 - 0.1]))
    assert foot > 1.3 * far


@pytest.mark.parametrize("incline_deg", [30.0, 75.0, 90.0])
def test_incline_is_respected(incline_deg: float) -> None:
    points = synthetic_test_field(seed=2, incline_deg=incline_deg).astype(np.float64)
    centred = points - points.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][2]
    a = math.radians(incline_deg)
    expected = np.array([0.0, -math.sin(a), math.cos(a)])
    angle = math.degrees(math.acos(min(1.0, abs(float(normal @ expected)))))
    assert angle < 1.0
    tilt = math.degrees(math.acos(min(1.0, abs(float(normal[2])))))
    assert abs(tilt - incline_deg) < 1.0
    # The same rocks in the wall frame whatever the incline.
    again = synthetic_test_field(seed=2, incline_deg=60.0).astype(np.float64)
    np.testing.assert_allclose(
        points @ wall_rotation(incline_deg), again @ wall_rotation(60.0), atol=2e-6
    )


@pytest.mark.parametrize(
    ("keyword", "value"),
    [
        ("incline_deg", 95.0),
        ("incline_deg", -1.0),
        ("incline_deg", math.nan),
        ("width_m", 0.0),
        ("height_m", -1.0),
        ("sensor_distance_m", 0.0),
        ("range_noise_m", -0.001),
        ("seed", -1),
        ("seed", 1.5),
    ],
)
def test_bad_arguments_are_refused_by_name(keyword: str, value: float) -> None:
    with pytest.raises(ValueError, match=keyword):
        synthetic_test_field(**{keyword: value})  # type: ignore[arg-type]


def test_noise_free_scan_lies_on_the_mesh(field_wall: np.ndarray) -> None:
    """With no range noise the bare wall is within the board's 0.8 mm roughness."""
    clean = synthetic_test_field(range_noise_m=0.0).astype(np.float64) @ wall_rotation(60.0)
    assert clean[:, 2].min() > -0.0009
    # Noise moves points; without it the bare wall is much flatter than in the default scan.
    assert np.std(clean[np.abs(clean[:, 2]) < 0.005, 2]) < 0.5 * np.std(
        field_wall[np.abs(field_wall[:, 2]) < 0.005, 2]
    )


def test_scan_origin_in_world_is_the_wall_frame_origin_rotated() -> None:
    origin = synthetic_scan_origin(75.0)
    np.testing.assert_allclose(
        origin, wall_rotation(75.0) @ scan_origin_wall(WIDTH_M, HEIGHT_M, SENSOR_M)
    )
    # In front of the wall: SENSOR_M out along the outward normal.
    assert np.isclose(origin @ wall_rotation(75.0)[:, 2], SENSOR_M)


def test_graspable_holds_are_dense_enough_to_climb(field: np.ndarray) -> None:
    """Stones spread on the board: a graspable hold within a few cm of most of the wall, and
    near each foot of the nominal start stance (0.55 m square about the origin).

    The first field (rocks packed at 40 % cover) fails this: a median 6.2 cm to the nearest
    graspable point, 11 cm at the 90th percentile, and 12.5 cm under limb_3's start foot.
    """
    from scipy.spatial import cKDTree  # noqa: PLC0415

    origin = synthetic_scan_origin()
    scored = assess(
        (field - origin).astype(np.float32), load_gripper("limbero"), MatchingSettings()
    )
    holds = ((scored.points_input[scored.graspable] + origin) @ wall_rotation(60.0))[:, :2]
    tree = cKDTree(holds)
    s, t = np.meshgrid(np.linspace(-0.7, 0.7, 57), np.linspace(-0.45, 0.45, 37))
    distance, _ = tree.query(np.column_stack([s.ravel(), t.ravel()]))
    assert np.median(distance) < 0.035
    assert np.percentile(distance, 90) < 0.07
    feet = np.array([[-0.276, 0.276], [-0.276, -0.276], [0.276, -0.276], [0.276, 0.276]])
    assert tree.query(feet)[0].max() < 0.05


def test_field_scores_sensibly_for_the_limbero_gripper(field: np.ndarray) -> None:
    """Some, not most, candidates graspable; a few dozen clusters, on the rocks' tops.

    Scored as the scanner saw it (relative to its origin), where the reference's rule for the
    plane normal (point back to the sensor) holds; in W the wall passes through the origin.
    """
    origin = synthetic_scan_origin()
    scored = assess(
        (field - origin).astype(np.float32), load_gripper("limbero"), MatchingSettings()
    )
    candidates, graspable = len(scored.score), int(scored.graspable.sum())
    assert candidates > 10_000
    assert 0.01 * candidates < graspable < 0.25 * candidates
    assert 5 <= len(scored.clusters_input) <= 80
    # The regression plane faces the scanner, i.e. out of the wall.
    normal_wall = wall_rotation(60.0)[:, 2]
    assert scored.rotation[:, 2] @ normal_wall > 0.99
    # Graspable points sit on rocks, well above the bare wall.
    heights = (scored.points_input[scored.graspable] + origin) @ normal_wall
    assert np.mean(heights > 0.01) > 0.95
