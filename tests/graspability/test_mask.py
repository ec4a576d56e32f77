"""The gripper mask against the reference's (spec B6)."""

from __future__ import annotations

import numpy as np
import pytest

from graspability._mask import build_gripper_mask, round_half_away, round_half_away_array
from graspability._settings import load_gripper

from .conftest import ParityRun


def test_c_rounding_goes_away_from_zero() -> None:
    assert [round_half_away(v) for v in (34.5, 12.5, -1.5, -0.5, 2.4, -2.6)] == [
        35, 13, -2, -1, 2, -3
    ]
    arr = np.array([0.5, 1.5, -0.5, 2.5], dtype=np.float32)
    assert round_half_away_array(arr).tolist() == [1.0, 2.0, -1.0, 3.0]


def test_mask_equals_the_reference_mask(parity_run: ParityRun) -> None:
    mask = build_gripper_mask(load_gripper("limbero"), 0.002)
    ref = parity_run.mask
    assert mask.as_uint8().shape == ref.shape == (88, 88, 14)
    assert np.array_equal(mask.as_uint8(), ref)


@pytest.mark.parametrize(
    ("voxel", "shape", "half", "radii", "solid"),
    [
        (0.002, (88, 88, 14), 43.5, (17, 6, 27), 71_540),
        (0.003, (58, 58, 9), 28.5, (11, 4, 18), 19_200),
        (0.004, (44, 44, 7), 21.5, (9, 3, 13), 8_548),
    ],
)
def test_limbero_table(
    voxel: float,
    shape: tuple[int, int, int],
    half: float,
    radii: tuple[int, int, int],
    solid: int,
) -> None:
    mask = build_gripper_mask(load_gripper("limbero"), voxel)
    assert mask.solid.shape == shape
    assert mask.half_size == half
    assert (mask.top_solid_radius, mask.clearance, mask.bottom_void_radius) == radii
    assert int(mask.solid.sum()) == solid


def test_2mm_layers_from_the_spine_tips_up() -> None:
    mask = build_gripper_mask(load_gripper("limbero"), 0.002)
    per_layer = mask.solid.sum(axis=(0, 1)).tolist()
    assert per_layer == [5452] * 4 + [7744] * 4 + [5924, 4572, 3396, 2392, 1560, 912]


def test_mask_is_symmetric_in_x_and_y() -> None:
    for name in ("limbero", "scar-e", "hubrobo"):
        mask = build_gripper_mask(load_gripper(name), 0.003)
        assert np.array_equal(mask.solid, mask.solid.transpose(1, 0, 2))
        assert np.array_equal(mask.solid, mask.solid[::-1, ::-1, :])


def test_rejects_non_positive_voxel() -> None:
    with pytest.raises(ValueError, match="voxel_size_m must be > 0"):
        build_gripper_mask(load_gripper("limbero"), 0.0)
