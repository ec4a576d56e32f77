"""The high-level controller hands out its bus requests and takes news through methods: the
system that owns the bus never writes the controller's fields."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from robot.control import _system
from robot.control import commands as cmd
from robot.control._high_level import BusRequest, ControlView, HighLevelController
from robot.control._settings import ControlSettings
from robot.control._system import wall_base_pose


def test_the_system_never_writes_the_controllers_fields():
    tree = ast.parse(Path(_system.__file__).read_text())
    written, touched = [], []
    for node in ast.walk(tree):
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AugAssign | ast.AnnAssign) else [])
        for target in targets:
            if (isinstance(target, ast.Attribute) and isinstance(target.value, ast.Attribute)
                    and target.value.attr == "controller"):
                written.append(f"line {node.lineno}: controller.{target.attr} =")
        if isinstance(node, ast.Attribute) and node.attr == "bus_requests":
            touched.append(f"line {node.lineno}")
    assert written == [] and touched == []


def test_bus_requests_are_taken_once_in_order(description):
    hlc = HighLevelController(description, ControlSettings())
    positions: dict[str, float] = {}
    for limb in description.limbs:
        positions.update(zip(limb.joint_names, limb.nominal_stance.as_array().tolist(),
                             strict=True))
        positions[limb.gripper_name] = 0.0
    view = ControlView(0.0, positions, np.asarray(wall_base_pose(description)),
                       dict.fromkeys(cmd.LIMB_NAMES, "verified"),
                       faults={"limb_2_gripper": ("overload",)})
    assert hlc.submit(cmd.RebootJoint("limb_2_gripper"), view).accepted
    hlc.request(BusRequest("rearm"))
    assert hlc.take_bus_requests() == [BusRequest("reboot", "limb_2_gripper"),
                                       BusRequest("rearm")]
    assert hlc.take_bus_requests() == []
    hlc.report("reboot of limb_2_gripper done")
    assert hlc.last_event == "reboot of limb_2_gripper done"
