"""A URDF of the robot generated from its description, so drawings match the kinematics.

Primitive geometry only (boxes, cylinders), joint names as in ``docs/architecture.md``, link
``base`` as root, and per limb a ``limb_<i>_foot`` link at the palm centre whose z axis is the palm
normal. The passive palm yaw is a fixed joint ``limb_<i>_palm_yaw``: it moves neither the foot nor
the normal (see :mod:`robot.kinematics._chain`). Each limb frame follows the kinematics: after the
yaw joint x is the limb's radial direction and the pitch axes are ``-y`` (positive lifts).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from robot._description import LimbDescription, RobotDescription

_MIN_INERTIA = 1e-6  # kg·m^2, keeps viewers and physics engines from dividing by zero


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.15g}" for v in values)


def _origin(
    parent: ET.Element,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(*xyz), rpy=_fmt(*rpy))


def _inertial(
    link: ET.Element, mass_kg: float, com: tuple[float, float, float], radius_m: float
) -> None:
    """A lumped mass as a solid sphere of ``radius_m`` (good enough for drawing and sanity)."""
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, com)
    ET.SubElement(inertial, "mass", value=_fmt(max(mass_kg, 1e-6)))
    i = max(0.4 * mass_kg * radius_m**2, _MIN_INERTIA)
    ET.SubElement(
        inertial, "inertia", ixx=_fmt(i), iyy=_fmt(i), izz=_fmt(i), ixy="0", ixz="0", iyz="0"
    )


def _x_cylinder(
    link: ET.Element, length_m: float, radius_m: float, material: str, start_m: float = 0.0
) -> None:
    """A cylinder along the link's x axis from ``start_m`` to ``start_m + length_m``."""
    visual = ET.SubElement(link, "visual")
    _origin(visual, (start_m + length_m / 2, 0.0, 0.0), (0.0, math.pi / 2, 0.0))
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, "cylinder", radius=_fmt(radius_m), length=_fmt(max(length_m, 1e-4)))
    ET.SubElement(visual, "material", name=material)


def _revolute(
    robot: ET.Element,
    name: str,
    *,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float],
    axis: tuple[float, float, float],
    description: RobotDescription,
) -> None:
    joint_desc = description.joint(name)
    servo = description.servo_model(joint_desc.model)
    joint = ET.SubElement(robot, "joint", name=name, type="revolute")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, xyz, rpy)
    ET.SubElement(joint, "axis", xyz=_fmt(*axis))
    velocity = servo.no_load_speed_rpm * 2 * math.pi / 60 / joint_desc.reduction
    ET.SubElement(
        joint,
        "limit",
        lower=_fmt(joint_desc.lower_rad),
        upper=_fmt(joint_desc.upper_rad),
        effort=_fmt(description.stall_torque_joint_nm(name)),
        velocity=_fmt(velocity),
    )


def _add_limb(robot: ET.Element, description: RobotDescription, limb: LimbDescription) -> None:
    geo, masses = limb.geometry, limb.masses
    n = limb.name
    pitch_axis = (0.0, -1.0, 0.0)
    tube = 0.012

    shoulder = ET.SubElement(robot, "link", name=f"{n}_shoulder")
    _inertial(shoulder, masses.shoulder_kg, (geo.yaw_to_pitch1_m, 0.0, 0.0), 0.04)
    _x_cylinder(shoulder, max(geo.yaw_to_pitch1_m, 0.02), 0.025, "servo")
    _revolute(
        robot,
        f"{n}_yaw",
        parent="base",
        child=f"{n}_shoulder",
        xyz=limb.mount_xyz_in_base_m,
        rpy=(0.0, 0.0, limb.mount_yaw_rad),
        axis=(0.0, 0.0, 1.0),
        description=description,
    )

    thigh = ET.SubElement(robot, "link", name=f"{n}_thigh")
    _inertial(thigh, masses.thigh_kg, (geo.thigh_m / 2, 0.0, 0.0), geo.thigh_m / 4)
    _x_cylinder(thigh, geo.thigh_m, tube, "cfrp")
    _revolute(
        robot,
        f"{n}_pitch1",
        parent=f"{n}_shoulder",
        child=f"{n}_thigh",
        xyz=(geo.yaw_to_pitch1_m, 0.0, 0.0),
        rpy=(0.0, 0.0, 0.0),
        axis=pitch_axis,
        description=description,
    )

    shank = ET.SubElement(robot, "link", name=f"{n}_shank")
    # the wrist servo sits at the shank's far end (on the wrist axis)
    shank_mass = masses.shank_kg + masses.wrist_kg
    shank_com = (masses.shank_kg * geo.shank_m / 2 + masses.wrist_kg * geo.shank_m) / max(
        shank_mass, 1e-9
    )
    _inertial(shank, shank_mass, (shank_com, 0.0, 0.0), geo.shank_m / 4)
    _x_cylinder(shank, geo.shank_m, tube, "cfrp")
    _revolute(
        robot,
        f"{n}_pitch2",
        parent=f"{n}_thigh",
        child=f"{n}_shank",
        xyz=(geo.thigh_m, 0.0, 0.0),
        rpy=(0.0, 0.0, 0.0),
        axis=pitch_axis,
        description=description,
    )

    gripper = ET.SubElement(robot, "link", name=f"{n}_gripper")
    _inertial(gripper, masses.gripper_kg, (geo.wrist_to_palm_m / 2, 0.0, 0.0), geo.gripper_radius_m)
    _x_cylinder(gripper, geo.wrist_to_palm_m, geo.gripper_radius_m, "gripper")
    _revolute(
        robot,
        f"{n}_wrist",
        parent=f"{n}_shank",
        child=f"{n}_gripper",
        xyz=(geo.shank_m, 0.0, 0.0),
        rpy=(0.0, 0.0, 0.0),
        axis=pitch_axis,
        description=description,
    )

    foot = ET.SubElement(robot, "link", name=f"{n}_foot")
    visual = ET.SubElement(foot, "visual")  # the palm: a thin disc in the foot's xy plane
    _origin(visual, (0.0, 0.0, 0.002))
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, "cylinder", radius=_fmt(geo.gripper_radius_m * 0.8), length="0.004")
    ET.SubElement(visual, "material", name="palm")
    palm_yaw = ET.SubElement(robot, "joint", name=f"{n}_palm_yaw", type="fixed")
    ET.SubElement(palm_yaw, "parent", link=f"{n}_gripper")
    ET.SubElement(palm_yaw, "child", link=f"{n}_foot")
    # foot z = palm normal = -(gripper x): a -90 deg turn about y
    _origin(palm_yaw, (geo.wrist_to_palm_m, 0.0, 0.0), (0.0, -math.pi / 2, 0.0))


def build_urdf(description: RobotDescription) -> str:
    """The robot as a URDF XML string (primitive geometry), generated from ``description``."""
    robot = ET.Element("robot", name=description.name.lower())
    for name, rgba in {
        "body": (0.25, 0.25, 0.28, 1.0),
        "servo": (0.1, 0.1, 0.1, 1.0),
        "cfrp": (0.15, 0.15, 0.15, 1.0),
        "gripper": (0.8, 0.45, 0.1, 1.0),
        "palm": (0.9, 0.8, 0.2, 1.0),
    }.items():
        material = ET.SubElement(robot, "material", name=name)
        ET.SubElement(material, "color", rgba=_fmt(*rgba))
    base = ET.SubElement(robot, "link", name="base")
    size = description.base.size_m
    _inertial(base, description.base.mass_kg, description.base.com_in_base_m, min(size) / 2)
    visual = ET.SubElement(base, "visual")
    _origin(visual, (0.0, 0.0, 0.0))
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, "box", size=_fmt(*size))
    ET.SubElement(visual, "material", name="body")
    for limb in description.limbs:
        _add_limb(robot, description, limb)
    ET.indent(robot)
    return ET.tostring(robot, encoding="unicode", xml_declaration=True) + "\n"
