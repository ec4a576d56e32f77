"""The simulated world over the protocol: its wall frame, and (in simulation) its truth."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from app import protocol as p
from app.recording import read_session
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer (conftest modules cannot be imported)
Factory = Callable[..., ScriptClient]


def test_welcome_carries_the_wall_incline(server_factory: Callable[..., RunningServer],
                                          client_factory: Factory) -> None:
    server = server_factory(incline_deg=70.0)
    client = client_factory(server)
    assert client.welcome is not None
    assert client.welcome.wall_incline_deg == 70.0


def test_sim_truth_reaches_a_ws_client_and_the_recording(
    server_factory: Callable[..., RunningServer], client_factory: Factory
) -> None:
    server = server_factory()
    client = client_factory(server)
    deadline = time.monotonic() + 20.0
    while len(client.truth) < 3:
        assert time.monotonic() < deadline, "no sim truth reached the client"
        time.sleep(0.05)
    truth = client.truth[-1]
    assert isinstance(truth, p.SimTruth)
    assert {g.limb for g in truth.grips} == set(p.LIMB_NAMES)
    assert all(g.state == "gripped" for g in truth.grips)
    # on the flat wall every grip holds the paper's best; together they carry the robot
    assert all(g.capacity_n == 150.0 and g.load_n is not None for g in truth.grips)
    total = np.sum([g.force_world_n for g in truth.grips], axis=0)
    assert total[2] == pytest.approx(9.81 * server.robot.description.total_mass_kg, rel=0.02)
    assert 5.0 <= truth.supply_power_w <= 30.0
    assert truth.sim_lag_s >= 0.0 and truth.sim_time_s > 0.0 and not truth.fallen
    seqs = [t.seq for t in client.truth]
    assert seqs == sorted(seqs)
    # a low rate of its own, apart from the 50 Hz telemetry, which carries no truth
    assert len(client.truth) < len(client.telemetry)
    assert "grips" not in client.latest().model_dump()
    server.stop()
    (path,) = server.recordings_dir.glob("*.mcap")
    recorded = [m for topic, _, m in read_session(path) if topic == "/sim/truth"]
    assert len(recorded) >= 3
    assert recorded[-1]["type"] == "sim_truth" and len(recorded[-1]["grips"]) == 4
