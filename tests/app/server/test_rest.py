"""REST routers: status, settings, robot, terrain (upload, job, map), recordings, OpenAPI."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from app import protocol as p

RunningServer = Any  # conftest.RunningServer


def _get(server: RunningServer, route: str, **kwargs: Any) -> httpx.Response:
    return httpx.get(server.http_url + route, timeout=10, **kwargs)


def test_status_reports_the_running_simulated_robot(shared_server: RunningServer) -> None:
    status = _get(shared_server, "/api/status").json()
    assert status["robot_running"] is True
    assert status["mode"] == "sim"
    assert status["protocol_version"] == p.PROTOCOL_VERSION
    assert status["recording"].endswith(".mcap")
    assert len(status["limbs"]) == 4


def test_settings_never_show_the_token(shared_server: RunningServer) -> None:
    response = _get(shared_server, "/api/settings")
    assert response.status_code == 200
    assert "token" not in response.json()
    assert shared_server.token not in response.text
    assert response.json()["telemetry_rate_hz"] == 50.0


def test_robot_description_and_urdf(shared_server: RunningServer) -> None:
    description = _get(shared_server, "/api/robot/description").json()
    assert [limb["name"] for limb in description["limbs"]] == [f"limb_{i}" for i in range(4)]
    urdf = _get(shared_server, "/api/robot/urdf")
    assert urdf.headers["content-type"].startswith("application/xml")
    assert "limb_3_wrist" in urdf.text


def test_openapi_lists_every_router(shared_server: RunningServer) -> None:
    paths = _get(shared_server, "/openapi.json").json()["paths"]
    for route in ("/api/status", "/api/settings", "/api/robot/urdf", "/api/terrain",
                  "/api/terrain/jobs/{job_id}", "/api/recordings", "/api/recordings/{name}"):
        assert route in paths, route


def test_status_page_is_served(shared_server: RunningServer) -> None:
    page = _get(shared_server, "/")
    assert page.status_code == 200 and "STOP" in page.text
    assert _get(shared_server, "/status.js").status_code == 200


def test_flat_wall_has_no_map_until_a_scan_is_scored(shared_server: RunningServer) -> None:
    response = _get(shared_server, "/api/terrain/map")
    assert response.status_code == 404
    assert "no terrain" in response.json()["detail"]


@pytest.mark.slow
def test_simulated_wall_map_is_there_at_start(
        server_factory: Callable[..., RunningServer]) -> None:
    server = server_factory(flat_wall=False)  # the scored synthetic test field
    document = _get(server, "/api/terrain/map", params={"max_points": 1000}).json()
    assert document["name"] == "simulated wall"
    assert 0 < len(document["points_m"]) <= 1000
    assert len(document["score"]) == len(document["graspable"]) == len(document["points_m"])
    assert any(document["graspable"])
    # the scorer's own clusters and voxel, so the console never clusters again
    scored = server.robot.terrain
    np.testing.assert_allclose(document["clusters_m"], scored.clusters_input, atol=1e-5)
    assert len(document["clusters_m"]) > 0
    assert document["voxel_size_m"] == pytest.approx(float(scored.voxel_size))


def test_upload_needs_the_token_and_scores_in_a_worker(shared_server: RunningServer,
                                                       tmp_path: Path) -> None:
    import graspability  # noqa: PLC0415

    scan = tmp_path / "wall.xyz"
    np.savetxt(scan, graspability.synthetic_test_field(seed=3), fmt="%.6f")
    body = scan.read_bytes()
    url = shared_server.http_url + "/api/terrain"
    refused = httpx.post(url, params={"filename": "wall.xyz"}, content=body, timeout=10)
    assert refused.status_code == 401
    headers = {"Authorization": f"Bearer {shared_server.token}"}
    bad_name = httpx.post(url, params={"filename": "../etc/passwd"}, content=body,
                          headers=headers, timeout=10)
    assert bad_name.status_code == 422
    baseline_start, baseline_sent = time.monotonic(), shared_server.hub.telemetry_sent
    time.sleep(2.0)
    baseline = (shared_server.hub.telemetry_sent - baseline_sent) / (
        time.monotonic() - baseline_start)
    telemetry_before = shared_server.hub.telemetry_sent
    started = time.monotonic()
    job = httpx.post(url, params={"filename": "wall.xyz"}, content=body, headers=headers,
                     timeout=10)
    assert job.status_code == 202, job.text
    job_id = job.json()["job_id"]
    states, progress = [], []
    while time.monotonic() - started < 120:
        summary = _get(shared_server, f"/api/terrain/jobs/{job_id}").json()
        states.append(summary["state"])
        progress.append(summary["progress"])
        if summary["state"] in {"done", "failed"}:
            break
        time.sleep(0.05)
    assert states[-1] == "done", summary
    assert progress == sorted(progress) and progress[-1] == 1.0
    elapsed = time.monotonic() - started
    # the telemetry pump kept its pace while the worker process scored (compared with the
    # pace just before, on the same host load)
    rate = (shared_server.hub.telemetry_sent - telemetry_before) / elapsed
    assert rate > 0.7 * baseline, (rate, baseline)
    document = _get(shared_server, f"/api/terrain/jobs/{job_id}/map").json()
    assert document["name"] == "wall.xyz" and document["points"] > 0
    assert np.isfinite(np.asarray(document["score"], dtype=float)).all()
    assert _get(shared_server, "/api/terrain/jobs/nope").status_code == 404


def test_broken_scan_fails_its_job_with_the_reason(shared_server: RunningServer) -> None:
    headers = {"Authorization": f"Bearer {shared_server.token}"}
    job = httpx.post(shared_server.http_url + "/api/terrain", params={"filename": "junk.pcd"},
                     content=b"# .PCD v0.7\nFIELDS x y z\n", headers=headers, timeout=10).json()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        summary = _get(shared_server, f"/api/terrain/jobs/{job['job_id']}").json()
        if summary["state"] in {"done", "failed"}:
            break
        time.sleep(0.05)
    assert summary["state"] == "failed"
    assert "junk.pcd" in summary["message"] or "PointCloudError" in summary["message"]
    response = _get(shared_server, f"/api/terrain/jobs/{job['job_id']}/map")
    assert response.status_code == 409


def test_recordings_list_and_download(shared_server: RunningServer) -> None:
    auth = {"headers": {"Authorization": f"Bearer {shared_server.token}"}}
    listing = _get(shared_server, "/api/recordings", **auth).json()
    assert len(listing) == 1
    name = listing[0]["name"]
    download = _get(shared_server, f"/api/recordings/{name}", **auth)
    assert download.status_code == 200
    assert download.content[:8] == b"\x89MCAP0\r\n"
    assert _get(shared_server, "/api/recordings/..%2Fsecret.mcap", **auth).status_code == 404
    assert _get(shared_server, "/api/recordings/nothing.mcap", **auth).status_code == 404


@pytest.mark.parametrize("route", ["/api/terrain/map?max_points=0", "/api/terrain/jobs/x/map"])
def test_bad_queries_are_refused(shared_server: RunningServer, route: str) -> None:
    assert _get(shared_server, route).status_code in {404, 422}
