"""One vocabulary: the protocol's words for limbs, grips, jogs and refusals are robot.control's.

``app/protocol.py`` never imports ``robot`` (a client needs only the protocol), so it writes the
robot's words out; this test holds the two sides together by comparing them, never by a list
of its own: a grip state or refusal code added on one side only fails here.
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path
from typing import get_args

from app import protocol
from robot import LIMB_NAMES as DESCRIPTION_LIMBS
from robot.control import GRIP_STATES as ROBOT_GRIP_STATES
from robot.control import GripState as RobotGripState
from robot.control import commands as robot_commands

APP = Path(protocol.__file__).resolve().parent


def test_limb_and_joint_names_are_the_robots() -> None:
    assert protocol.LIMB_NAMES == tuple(robot_commands.LIMB_NAMES) == tuple(DESCRIPTION_LIMBS)
    assert set(get_args(protocol.LimbName)) == set(robot_commands.LIMB_NAMES)
    assert set(protocol.JOINT_NAMES) == set(get_args(protocol.JointName))


def test_grip_states_are_the_robots_plus_the_protocols_own() -> None:
    assert tuple(protocol.GRIP_STATES) == tuple(ROBOT_GRIP_STATES)  # what the robot sends now
    wire = set(get_args(protocol.GripState))
    robot = set(get_args(RobotGripState))
    assert robot <= wire, f"robot grip states the protocol cannot carry: {robot - wire}"
    assert wire - robot == set(protocol.PROTOCOL_ONLY_GRIP_STATES), (
        f"protocol grip states robot.control does not know: {wire - robot}")


def test_jog_expiry_is_the_robots() -> None:
    assert protocol.JOG_EXPIRY_S == robot_commands.JOG_EXPIRY_S


def test_refusal_codes_are_the_robots_plus_the_servers() -> None:
    robot = set(robot_commands.REFUSAL_CODES) - {"ok"}
    assert set(protocol.ROBOT_REFUSAL_CODES) == robot, (
        f"only in robot.control: {robot - protocol.ROBOT_REFUSAL_CODES}; "
        f"only in the protocol: {protocol.ROBOT_REFUSAL_CODES - robot}")
    server = {code.value for code in protocol.RefusalCode}
    assert "internal_error" in server
    assert protocol.ACK_CODES == server | robot
    assert "ok" not in protocol.ACK_CODES  # an accepted ack carries no code


def _code_literals(tree: ast.AST) -> set[str]:
    """String constants the server passes as a refusal code: ``code="..."`` keywords and the
    code argument of ``_ack(client, id, type, CODE, text)``."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        for keyword in node.keywords:
            if keyword.arg == "code" and isinstance(keyword.value, ast.Constant) \
                    and isinstance(keyword.value.value, str):
                found.add(keyword.value.value)
        if isinstance(node.func, ast.Attribute) and node.func.attr == "_ack" \
                and len(node.args) >= 4 and isinstance(node.args[3], ast.Constant) \
                and isinstance(node.args[3].value, str):
            found.add(node.args[3].value)
    return found


def test_every_code_the_server_writes_out_is_in_the_vocabulary() -> None:
    written: dict[str, set[str]] = {}
    for path in sorted((APP / "server").glob("*.py")):
        codes = _code_literals(ast.parse(path.read_text()))
        if codes - protocol.ACK_CODES:
            written[path.name] = codes - protocol.ACK_CODES
    assert written == {}, f"refusal codes outside protocol.ACK_CODES: {written}"


def test_the_protocol_does_not_import_robot() -> None:
    tree = ast.parse(inspect.getsource(protocol))
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                for alias in node.names}
    imported |= {node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not any(name == "robot" or name.startswith("robot.") for name in imported), imported
