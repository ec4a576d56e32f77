"""The checks against the rock reach the wire: a foothold inside the wall and a base move into
it are refused with the robot's codes (in the protocol's vocabulary) and words, over a real
uvicorn on the simulated robot."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app import protocol as p
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer
Factory = Callable[..., ScriptClient]


def _t(vector: np.ndarray) -> tuple[float, float, float]:
    return (float(vector[0]), float(vector[1]), float(vector[2]))


def test_a_foothold_in_the_wall_and_a_base_move_into_it_are_refused_on_the_wire(
    server: RunningServer, client_factory: Factory
) -> None:
    client = client_factory(server, token=server.token, name="operator")
    telemetry = client.wait_for(lambda t: t.T_world_base is not None and bool(t.limbs),
                                timeout_s=10)
    T = np.array(telemetry.T_world_base)
    normal = T[:3, 2]
    foot = np.array(next(x for x in telemetry.limbs if x.limb == "limb_0").foot_world_m)
    preview = client.preview(p.PreviewFoothold(
        id="in", limb="limb_0", point_world_m=_t(foot - 0.10 * normal), normal_world=_t(normal)))
    assert not preview.feasible and preview.code == "inside_terrain", preview
    assert "inside the rock" in preview.message
    assert preview.code in p.ACK_CODES
    moved = client.send(p.MoveBase(id="mb", displacement_world_m=_t(-0.07 * normal)))
    assert not moved.accepted and moved.code == "terrain_clearance", moved
    assert "clearance required" in moved.message and moved.code in p.ACK_CODES
