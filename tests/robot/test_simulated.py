"""The simulated robot is assembled outside ``robot.control``: the real control path never
loads the emulator (belief versus truth: control sees only what hardware could measure)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import robot.control
import robot.simulated


def test_importing_the_control_never_loads_the_emulator() -> None:
    probe = (
        "import sys, robot.control, robot.control.commands, robot.control.safety; "
        "print(sorted(m for m in sys.modules if m == 'robot.sim' or m.startswith('robot.sim.')))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "[]", out.stdout


def test_no_control_module_imports_the_emulator() -> None:
    offenders = []
    for path in sorted(Path(robot.control.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = ([alias.name for alias in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.name}: {n}" for n in names
                          if n == "robot.sim" or n.startswith(("robot.sim.", "robot.simulated"))]
    assert offenders == []


def test_the_simulated_robot_has_its_public_home() -> None:
    assert issubclass(robot.simulated.SimulatedRobotSystem, robot.control.RobotSystem)
    assert callable(robot.simulated.simulated_system)
    assert not hasattr(robot.control, "simulated_system")
