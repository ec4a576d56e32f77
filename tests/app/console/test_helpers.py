"""The console's pure helpers: ray picking, colours, display thinning, polygons, buffers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.console._colormap import SCORE_STOPS, legend_html, legend_text, score_colors
from app.console._downsample import display_indices, local_origin
from app.console._picking import nearest_point, pick_point_along_ray
from app.console._plot_buffer import RollingSeries, window_before
from app.console._support import polygon_segments, project_along, support_polygon_order


def _grid(z: float = 0.0) -> np.ndarray:
    xs, ys = np.meshgrid(np.linspace(-0.5, 0.5, 101), np.linspace(-0.5, 0.5, 101))
    return np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)], axis=1).astype(np.float32)


def test_pick_hits_the_point_under_a_vertical_ray() -> None:
    pts = _grid()
    idx = pick_point_along_ray(pts, (0.2, -0.1, 2.0), (0, 0, -1), radius_m=0.004)
    assert idx is not None
    np.testing.assert_allclose(pts[idx], (0.2, -0.1, 0.0), atol=1e-6)


def test_pick_takes_the_front_surface_not_the_one_behind() -> None:
    front, back = _grid(0.0), _grid(-0.3)
    pts = np.concatenate([back, front])
    idx = pick_point_along_ray(pts, (0.1, 0.1, 1.0), (0, 0, -2.0), radius_m=0.004)
    assert idx is not None and pts[idx, 2] == 0.0


def test_pick_oblique_ray_and_miss() -> None:
    pts = _grid()
    target = np.array([0.3, 0.3, 0.0])
    origin = np.array([-1.0, -1.0, 1.5])
    idx = pick_point_along_ray(pts, origin, target - origin, radius_m=0.004)
    assert idx is not None
    np.testing.assert_allclose(pts[idx], target, atol=1e-6)
    assert pick_point_along_ray(pts, (5, 5, 1), (0, 0, -1), radius_m=0.004) is None
    # A ray pointing away from the cloud sees nothing behind the camera.
    assert pick_point_along_ray(pts, (0, 0, 1), (0, 0, 1), radius_m=0.004) is None


def test_pick_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="ray_direction"):
        pick_point_along_ray(_grid(), (0, 0, 1), (0, 0, 0), radius_m=0.01)
    with pytest.raises(ValueError, match="shape"):
        pick_point_along_ray(np.zeros((4, 2)), (0, 0, 1), (0, 0, -1), radius_m=0.01)
    with pytest.raises(ValueError, match="radius_m"):
        pick_point_along_ray(_grid(), (0, 0, 1), (0, 0, -1), radius_m=0.0)
    assert pick_point_along_ray(np.zeros((0, 3)), (0, 0, 1), (0, 0, -1), radius_m=0.01) is None


def test_nearest_point() -> None:
    pts = _grid()
    assert np.allclose(pts[nearest_point(pts, (0.101, 0.199, 0.05))], (0.1, 0.2, 0.0), atol=1e-6)
    with pytest.raises(ValueError):
        nearest_point(np.zeros((0, 3)), (0, 0, 0))


def test_score_colors_follow_the_stops_and_clip() -> None:
    stops = np.array([s for s, _ in SCORE_STOPS])
    colors = score_colors(stops)
    assert colors.dtype == np.uint8 and colors.shape == (len(stops), 3)
    for (_, rgb), got in zip(SCORE_STOPS, colors, strict=True):
        assert tuple(int(c) for c in got) == rgb
    np.testing.assert_array_equal(score_colors([-20, 150]), score_colors([0, 100]))
    mid = score_colors([12.5])[0].astype(int)
    expected = (np.array(SCORE_STOPS[0][1]) + np.array(SCORE_STOPS[1][1])) / 2
    assert np.all(np.abs(mid - expected) <= 1)


def test_legend_names_the_threshold() -> None:
    assert "≥ 60 %" in legend_html(graspable_threshold=60)
    assert "≥" not in legend_html()
    # One legend everywhere: the markers are explained even without a threshold.
    assert "magenta: graspable (a click on it takes that point)" in legend_html()
    assert "not feasible" in legend_html()


def test_display_indices_keep_flagged_points_and_cap() -> None:
    pts = np.random.default_rng(1).normal(size=(10_000, 3))
    keep = np.zeros(10_000, dtype=bool)
    keep[::97] = True
    idx = display_indices(pts, 2_000, keep=keep)
    assert len(idx) == 2_000 and len(np.unique(idx)) == 2_000
    assert np.all(np.isin(np.flatnonzero(keep), idx))
    np.testing.assert_array_equal(idx, display_indices(pts, 2_000, keep=keep))
    np.testing.assert_array_equal(display_indices(pts[:50], 2_000), np.arange(50))
    with pytest.raises(ValueError, match="keep"):
        display_indices(pts, 100, keep=keep[:5])
    with pytest.raises(ValueError, match="max_points"):
        display_indices(pts, 0)


def test_local_origin_keeps_millimetres_in_float16_range() -> None:
    pts = np.array([[1000.0, 2000.0, 5.0], [1000.5, 2000.4, 5.2]])
    np.testing.assert_allclose(local_origin(pts), (1000.25, 2000.2, 5.1))


def test_support_polygon_drops_inner_foot_and_orders_ccw() -> None:
    feet = np.array([[0.2, 0.2, 0.0], [-0.2, 0.2, 0.0], [-0.2, -0.2, 0.0], [0.2, -0.2, 0.0],
                     [0.0, 0.05, 0.0]])
    order = support_polygon_order(feet, (0, 0, -9.81))
    assert sorted(order.tolist()) == [0, 1, 2, 3]
    poly = feet[order][:, :2]
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    assert area == pytest.approx(0.16)


def test_support_polygon_sees_along_tilted_gravity() -> None:
    # Feet stacked along gravity project onto one point: the hull loses one of them.
    g = np.array([0.0, -1.0, -1.0])
    feet = np.array([[0.0, 0.0, 0.0], [0.0, -0.1, -0.1], [0.3, 0.0, 0.0], [0.0, 0.3, -0.3]])
    order = support_polygon_order(feet, g)
    assert len(order) == 3
    with pytest.raises(ValueError, match="gravity"):
        support_polygon_order(feet, (0, 0, 0))


def test_polygon_segments_close_the_loop() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], dtype=float)
    seg = polygon_segments(v)
    assert seg.shape == (3, 2, 3) and seg.dtype == np.float32
    np.testing.assert_array_equal(seg[-1], [[1, 1, 0], [0, 0, 0]])
    assert polygon_segments(v[:2]).shape == (1, 2, 3)
    assert polygon_segments(v[:1]).shape == (0, 2, 3)


def test_project_along_gravity() -> None:
    out = project_along([[1.0, 2.0, 3.0]], (0, 0, -9.81), (0, 0, 0.5))
    np.testing.assert_allclose(out, [[1.0, 2.0, 0.5]])


def test_rolling_series_wraps_in_time_order() -> None:
    buf = RollingSeries(capacity=4, n_series=2)
    for k in range(6):
        buf.append(float(k), [k, -k])
    t, a, b = buf.arrays(time_offset_s=5.0)
    np.testing.assert_array_equal(t, [-3, -2, -1, 0])
    np.testing.assert_array_equal(a, [2, 3, 4, 5])
    np.testing.assert_array_equal(b, [-2, -3, -4, -5])
    with pytest.raises(ValueError, match="time order"):
        buf.append(1.0, [0, 0])
    with pytest.raises(ValueError, match="expected 2"):
        buf.append(9.0, [0])
    assert len(buf) == 4
    buf.clear()
    assert len(buf) == 0 and buf.arrays()[0].size == 0


def test_window_before_cursor() -> None:
    t = np.arange(10.0)
    assert window_before(t, 5.0, 2.0) == slice(4, 6)
    assert window_before(t, -1.0, 2.0) == slice(0, 0)


def test_thin_window_keeps_the_last_30_s_newest_sample_and_caps_points() -> None:
    from app.console._plots_panel import thin_window  # noqa: PLC0415

    t = np.arange(0.0, 60.0, 0.02)
    t_out, y_out = thin_window((t, 2 * t), window_s=30.0, max_points=400)
    assert len(t_out) <= 400 and t_out.dtype == np.float32
    assert t_out[-1] == pytest.approx(t[-1]) and t_out[0] >= t[-1] - 30.0
    np.testing.assert_allclose(y_out, 2 * t_out, rtol=1e-6)
    assert np.all(np.diff(t_out) > 0)
    short = thin_window((t[:10], t[:10]), window_s=30.0, max_points=400)
    assert len(short[0]) == 10


def test_the_readme_has_the_consoles_one_legend() -> None:
    """Issue #10 item 4: the README said 'red = graspable'; graspable is the magenta ◆."""
    readme = " ".join((Path(__file__).parents[3] / "README.md").read_text().split())
    assert legend_text() in readme
    assert "red = graspable" not in readme
