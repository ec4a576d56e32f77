"""The generated URDF draws the same robot the kinematics computes."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yourdfpy
from hypothesis import given, settings
from hypothesis import strategies as st

from robot import RobotDescription, load_robot_description
from robot.kinematics import limb_forward
from robot.urdf import build_urdf

_DESCRIPTION = load_robot_description()


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    return yourdfpy.URDF.load(io.BytesIO(build_urdf(_DESCRIPTION).encode()), load_meshes=False)


@pytest.fixture(scope="module")
def description() -> RobotDescription:
    return _DESCRIPTION


def test_structure_follows_the_contract(urdf: yourdfpy.URDF, description: RobotDescription) -> None:
    assert urdf.base_link == "base"
    assert sorted(urdf.actuated_joint_names) == sorted(description.joint_names)
    for limb in description.limbs:
        assert f"{limb.name}_foot" in urdf.link_map
        assert urdf.joint_map[f"{limb.name}_palm_yaw"].type == "fixed"


def test_joint_limits_match(urdf: yourdfpy.URDF, description: RobotDescription) -> None:
    for name, (lower, upper) in description.joint_limits().items():
        limit = urdf.joint_map[name].limit
        assert limit.lower == pytest.approx(lower)
        assert limit.upper == pytest.approx(upper)
        assert limit.effort == pytest.approx(description.stall_torque_joint_nm(name))


def test_masses_add_up(description: RobotDescription) -> None:
    root = ET.fromstring(build_urdf(description))
    total = sum(float(m.get("value", "0")) for m in root.iter("mass"))
    assert total == pytest.approx(description.total_mass_kg, abs=1e-4)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=16, max_size=16))
def test_urdf_fk_equals_ours(urdf: yourdfpy.URDF, fractions: list[float]) -> None:
    cfg: dict[str, float] = {}
    q_by_limb = {}
    k = 0
    for limb in _DESCRIPTION.limbs:
        q = limb.lower_rad + np.array(fractions[k : k + 4]) * (limb.upper_rad - limb.lower_rad)
        k += 4
        q_by_limb[limb.name] = q
        cfg.update(zip(limb.joint_names, q.tolist(), strict=True))
    urdf.update_cfg(cfg)
    for limb in _DESCRIPTION.limbs:
        ours = limb_forward(limb, q_by_limb[limb.name])
        T = urdf.get_transform(frame_to=f"{limb.name}_foot", frame_from="base")
        np.testing.assert_allclose(T[:3, 3], ours.foot_in_base, atol=1e-9)
        np.testing.assert_allclose(T[:3, 2], ours.palm_normal_in_base, atol=1e-9)
