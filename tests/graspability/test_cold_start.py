"""What a new process loads for a map: the engine's import graph, not its timing (bench/).

``bench/scoring.py`` measures the cold and warm figures; these tests pin the structure they
rest on: reading and checking a scan loads no numba, and a whole map loads no ``scipy.linalg``
(numba's CPU target would import it, ~0.3 s, for a flag no kernel needs; see ``_jit.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys

_MAP = """
import json, sys
import numpy as np
import graspability as g
x = np.arange(0.0, 0.4, 0.005)
gx, gy = np.meshgrid(x, x)
gz = 0.015 * np.sin(40 * gx) * np.cos(35 * gy)
points = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
scored = g.assess(points, g.load_gripper("limbero"), g.MatchingSettings(voxel_size_m=0.004))
loaded = sorted(m for m in sys.modules if m.split(".")[0] in {"numba", "scipy"})
print(json.dumps({"graspable": scored.counts["graspable"], "modules": loaded}))
"""


def _modules_after(code: str) -> dict[str, object]:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600, check=True)
    result: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def test_reading_and_checking_a_scan_loads_no_numba() -> None:
    result = _modules_after(
        "import json, sys; import graspability._io, graspability._settings, graspability; "
        "graspability.load_gripper('limbero'); "
        "print(json.dumps({'modules': [m for m in sys.modules if m.startswith('numba')]}))")
    assert result["modules"] == []


def test_a_map_loads_no_scipy_linalg() -> None:
    result = _modules_after(_MAP)
    assert isinstance(result["graspable"], int) and result["graspable"] > 0
    modules = result["modules"]
    assert isinstance(modules, list) and "numba" in modules
    # with the kernels compiled here or loaded from numba's cache (test_kernel_cache.py checks
    # both apart: a compile imports numba.np.arraymath, which asks for scipy.linalg)
    assert "scipy.linalg" not in modules
