"""A scripted client climbs one full step through /ws: swing a limb, grip, push the base up."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import httpx
import numpy as np
import pytest

from app import protocol as p
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer
Factory = Callable[..., ScriptClient]

INCLINE = math.radians(60.0)
UP_SLOPE = np.array([0.0, math.cos(INCLINE), math.sin(INCLINE)])
WALL_NORMAL = (0.0, -math.sin(INCLINE), math.cos(INCLINE))


def _limb(t: p.Telemetry, limb: str) -> p.LimbTelemetry:
    return next(x for x in t.limbs if x.limb == limb)


def _idle(t: p.Telemetry) -> bool:
    return t.primitive is None or t.primitive.progress >= 1.0


def _foothold_candidates(server: RunningServer, foot: np.ndarray) -> list[np.ndarray]:
    """Graspable map points 2-8 cm up-slope of the foot and within 4 cm across, nearest to
    4 cm first; on a flat wall (no map), points of the wall plane up-slope of the foot.
    (Around limb_0's start hold there are none 2-6 cm up and within 3 cm across: the window
    found some only while a released foot sprang 11 mm off its hold.)"""
    response = httpx.get(f"{server.http_url}/api/terrain/map", timeout=10)
    if response.status_code == 404:
        on_wall = foot - (foot @ np.asarray(WALL_NORMAL)) * np.asarray(WALL_NORMAL)
        return [on_wall + d * UP_SLOPE for d in (0.04, 0.03, 0.05, 0.02)]
    document = response.json()
    points = np.asarray(document["points_m"], dtype=float)
    graspable = points[np.asarray(document["graspable"], dtype=bool)]
    offset = graspable - foot
    along = offset @ UP_SLOPE
    lateral = np.linalg.norm(offset - np.outer(along, UP_SLOPE), axis=1)
    keep = (along > 0.02) & (along < 0.08) & (lateral < 0.04)
    order = np.argsort(np.abs(along[keep] - 0.04) + lateral[keep])
    return list(graspable[keep][order])


@pytest.mark.slow
@pytest.mark.parametrize("wall", [
    "flat",
    "synthetic field",
])
def test_scripted_client_climbs_one_step(server_factory: Callable[..., RunningServer],
                                         client_factory: Factory, wall: str) -> None:
    # a long climb: a 2 s heartbeat timeout keeps a host stall from ending it (the 0.5 s
    # default is what test_link_loss checks)
    server = server_factory(flat_wall=wall == "flat", heartbeat_timeout_s=2.0)
    client = client_factory(server, token=server.token, name="climber")
    assert client.role == "controller"
    start = client.wait_for(lambda t: all(x.grip == "verified" for x in t.limbs), timeout_s=60)
    base_start = np.asarray(start.T_world_base)[:3, 3]

    assert client.send(p.SelectSwingLimb(id=client.next_id(), limb="limb_0")).accepted
    ack = client.send(p.Release(id=client.next_id(), limb="limb_0"))
    assert ack.accepted, ack
    released = client.wait_for(lambda t: _limb(t, "limb_0").grip == "open" and _idle(t),
                               timeout_s=30)
    foot = np.asarray(_limb(released, "limb_0").foot_world_m)

    chosen = None
    refusals: dict[str, int] = {}
    for point in _foothold_candidates(server, foot)[:40]:
        preview = client.preview(p.PreviewFoothold(
            id=client.next_id(), limb="limb_0", point_world_m=tuple(point),
            normal_world=WALL_NORMAL))
        why = f"{preview.code}: {preview.message}"
        refusals[why] = refusals.get(why, 0) + 1
        if preview.feasible:
            chosen = point
            # no terrain on a flat wall: the preview says "unknown", not "graspable"
            assert preview.graspable is (None if server.settings.flat_wall else True)
            assert preview.stability_margin_m is not None and preview.stability_margin_m > 0
            assert preview.min_torque_margin_nm is not None and preview.min_torque_margin_nm > 0
            break
    assert chosen is not None, f"no feasible graspable foothold 2-8 cm up-slope: {refusals}"

    ack = client.send(p.SetFoothold(id=client.next_id(), limb="limb_0",
                                    point_world_m=tuple(chosen), normal_world=WALL_NORMAL))
    assert ack.accepted, ack
    client.wait_for(lambda t: t.primitive is not None, timeout_s=5)
    placed = client.wait_for(_idle, timeout_s=60)
    foot_now = np.asarray(_limb(placed, "limb_0").foot_world_m)
    # within 2 cm: the compliant servos let a swinging foot sag ~11 mm under its own weight and
    # the control does not yet feed the predicted deflection forward (#11, noted)
    assert np.linalg.norm(foot_now - chosen) < 0.02, (foot_now, chosen, placed.last_event)

    assert client.send(p.Grip(id=client.next_id(), limb="limb_0")).accepted
    client.wait_for(lambda t: _limb(t, "limb_0").grip == "verified" and _idle(t), timeout_s=30)

    ack = client.send(p.MoveBase(id=client.next_id(),
                                 displacement_world_m=tuple(0.02 * UP_SLOPE)))
    assert ack.accepted, ack
    client.wait_for(lambda t: t.primitive is not None, timeout_s=5)
    done = client.wait_for(_idle, timeout_s=60)
    climbed = (np.asarray(done.T_world_base)[:3, 3] - base_start) @ UP_SLOPE
    assert climbed == pytest.approx(0.02, abs=0.005), (done.last_event, done.limbs)
    assert all(x.grip == "verified" for x in done.limbs)
    assert done.stability_margin_m is not None and done.stability_margin_m > 0
