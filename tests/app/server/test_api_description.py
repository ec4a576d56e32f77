"""The API described: every REST answer has a model in OpenAPI and matches it, the bearer token
is a security scheme, and the WebSocket protocol's JSON Schema is served and true.

Real answers of a real server are checked against the documents it publishes
(``/openapi.json``, ``/api/protocol/schema``), with ``jsonschema``.
"""

from __future__ import annotations

import json
import time
from typing import Any, get_args

import httpx
import jsonschema
import numpy as np
import pytest
from pydantic import BaseModel

from app import protocol as p
from app.server._terrain import ScoredMap

RunningServer = Any  # conftest.RunningServer

Validator = jsonschema.Draft202012Validator


def _get(server: RunningServer, route: str, **kwargs: Any) -> httpx.Response:
    return httpx.get(server.http_url + route, timeout=10, **kwargs)


@pytest.fixture(scope="module")
def openapi(shared_server: RunningServer) -> dict[str, Any]:
    document: dict[str, Any] = _get(shared_server, "/openapi.json").json()
    return document


def _api_routes(openapi: dict[str, Any]) -> list[tuple[str, str]]:
    """Every operation the server publishes (FastAPI lists each route of each router)."""
    return [(path, method) for path, item in openapi["paths"].items() for method in item]


def _resolve(openapi: dict[str, Any], schema: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        schema = openapi["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
    return schema


def _response_schema(openapi: dict[str, Any], path: str, method: str,
                     code: str) -> dict[str, Any]:
    content = openapi["paths"][path][method]["responses"][code]["content"]
    schema: dict[str, Any] = dict(next(iter(content.values()))["schema"])
    schema["components"] = openapi["components"]  # so the $refs resolve inside it
    return schema


def _check(openapi: dict[str, Any], response: httpx.Response, path: str,
           method: str = "get") -> None:
    schema = _response_schema(openapi, path, method, str(response.status_code))
    errors = sorted(Validator(schema).iter_errors(response.json()), key=lambda e: list(e.path))
    assert not errors, f"{method} {path} {response.status_code}: {errors[0].message} at " \
                       f"{list(errors[0].path)}"


def test_every_route_describes_its_answer(shared_server: RunningServer,
                                          openapi: dict[str, Any]) -> None:
    routes = _api_routes(openapi)
    assert {path for path, _ in routes} >= {
        "/api/status", "/api/settings", "/api/robot/description", "/api/robot/urdf",
        "/api/terrain", "/api/terrain/jobs", "/api/terrain/jobs/{job_id}",
        "/api/terrain/jobs/{job_id}/map", "/api/terrain/map", "/api/recordings",
        "/api/recordings/{name}", "/api/protocol/schema"}
    for path, method in routes:
        operation = openapi["paths"][path][method]
        success = next(code for code in operation["responses"] if code.startswith("2"))
        content = operation["responses"][success]["content"]
        for media, body in content.items():
            schema = body["schema"]
            if media == "application/json":
                target = _resolve(openapi, schema.get("items", schema))
                # a model with named fields, not "any object"
                assert target.get("properties"), (path, method, schema)
                assert target.get("additionalProperties") is not True, (path, method)
            else:
                assert schema.get("type") == "string", (path, method, media)
        for code, answer in operation["responses"].items():
            if code.startswith(("4", "5")):
                ref = answer["content"]["application/json"]["schema"]["$ref"]
                # FastAPI's own HTTPValidationError for a parameter that fails validation
                allowed = ("/ErrorResponse", "/HTTPValidationError") if code == "422" \
                    else ("/ErrorResponse",)
                assert ref.endswith(allowed), (path, method, code)


def test_the_control_token_is_a_bearer_security_scheme(shared_server: RunningServer,
                                                       openapi: dict[str, Any]) -> None:
    schemes = openapi["components"]["securitySchemes"]
    bearer = [name for name, s in schemes.items() if s == {**s, "type": "http",
                                                           "scheme": "bearer"}]
    assert len(bearer) == 1, schemes
    secured = {(path, method) for path, method in _api_routes(openapi)
               if {bearer[0]: []} in openapi["paths"][path][method].get("security", [])}
    assert ("/api/terrain", "post") in secured
    for path, method in _api_routes(openapi):  # secured in OpenAPI exactly when it asks
        url = shared_server.http_url + path.replace("{job_id}", "x").replace("{name}", "x")
        answer = httpx.request(method.upper(), url, timeout=10)
        assert (answer.status_code == 401) == ((path, method) in secured), (path, method)
        if (path, method) in secured:
            assert "401" in openapi["paths"][path][method]["responses"], (path, method)
    url = shared_server.http_url + "/api/terrain"
    for headers in ({}, {"Authorization": "Bearer wrong-token"},
                    {"Authorization": f"Basic {shared_server.token}"}):
        refused = httpx.post(url, params={"filename": "a.xyz"}, content=b"1 2 3\n",
                             headers=headers, timeout=10)
        assert refused.status_code == 401, headers
        assert refused.headers["www-authenticate"] == "Bearer"
        _check(openapi, refused, "/api/terrain", "post")


def test_real_answers_match_their_models(shared_server: RunningServer,
                                         openapi: dict[str, Any]) -> None:
    token = {"Authorization": f"Bearer {shared_server.token}"}
    for path in ("/api/status", "/api/settings", "/api/robot/description", "/api/recordings",
                 "/api/terrain/jobs", "/api/protocol/schema"):
        response = _get(shared_server, path, headers=token)
        assert response.status_code == 200, path
        _check(openapi, response, path)
    assert "token" not in _get(shared_server, "/api/settings").json()
    missing = _get(shared_server, "/api/terrain/map")
    assert missing.status_code == 404
    _check(openapi, missing, "/api/terrain/map")
    _check(openapi, _get(shared_server, "/api/terrain/jobs/nope"), "/api/terrain/jobs/{job_id}")
    _check(openapi, _get(shared_server, "/api/recordings/nope.mcap", headers=token),
           "/api/recordings/{name}")
    for path, params in (("/api/terrain/map", {"max_points": 0}),
                         ("/api/terrain/jobs/{job_id}/map", {"max_points": "many"})):
        invalid = _get(shared_server, path.replace("{job_id}", "x"), params=params)
        assert invalid.status_code == 422, path
        _check(openapi, invalid, path)


def test_a_job_and_a_map_match_their_models(shared_server: RunningServer,
                                            openapi: dict[str, Any]) -> None:
    headers = {"Authorization": f"Bearer {shared_server.token}"}
    job = httpx.post(shared_server.http_url + "/api/terrain", params={"filename": "bad.xyz"},
                     content=b"this is not a point cloud\n", headers=headers, timeout=10)
    assert job.status_code == 202
    _check(openapi, job, "/api/terrain", "post")
    job_id = job.json()["job_id"]
    not_yet = _get(shared_server, f"/api/terrain/jobs/{job_id}/map")
    assert not_yet.status_code == 409  # queued, running or failed: no map
    _check(openapi, not_yet, "/api/terrain/jobs/{job_id}/map")
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        summary = _get(shared_server, f"/api/terrain/jobs/{job_id}")
        _check(openapi, summary, "/api/terrain/jobs/{job_id}")
        if summary.json()["state"] in {"done", "failed"}:
            break
        time.sleep(0.1)
    assert summary.json()["state"] == "failed" and summary.json()["message"]
    _check(openapi, _get(shared_server, "/api/terrain/jobs"), "/api/terrain/jobs")

    rng = np.random.default_rng(0)
    terrain = shared_server.app.state.terrain
    terrain.latest = ScoredMap(
        "test map", rng.random((500, 3)).astype(np.float32),
        rng.uniform(0, 100, 500).astype(np.float32), rng.random(500) > 0.5,
        {"fill": 0.01}, 0.004, rng.random((3, 3)).astype(np.float32))
    try:
        answer = _get(shared_server, "/api/terrain/map", params={"max_points": 100})
        assert answer.status_code == 200
        _check(openapi, answer, "/api/terrain/map")
        assert answer.json()["stride"] == 5 and len(answer.json()["points_m"]) == 100
        assert len(answer.json()["clusters_m"]) == 3
    finally:
        terrain.latest = None


# ---------------------------------------------------------------- the WebSocket protocol

def _union_types(union: Any) -> dict[str, type[BaseModel]]:
    """Every model of a discriminated union, by its ``type`` literal."""
    members = get_args(get_args(union)[0])
    return {model.model_fields["type"].default: model for model in members}


_JOINTS = tuple(p.JointTelemetry(name=n, position_rad=0.1, velocity_rad_s=0.0, current_a=0.2,
                                 torque_nm=0.3, torque_limit_nm=4.1, torque_margin_nm=3.8,
                                 temperature_c=30.0, power_w=2.4, torque_enabled=True)
                for n in p.JOINT_NAMES)
CLIENT_SAMPLES: list[BaseModel] = [
    p.Hello(version=p.PROTOCOL_VERSION, token="secret-token", client="test"),
    p.TakeControl(id="t1", token="secret-token"),
    p.SelectSwingLimb(id="s1", limb="limb_2"),
    p.SetFoothold(id="f1", limb="limb_0", point_world_m=(0.1, 0.2, 0.0),
                  normal_world=(0.0, -0.866, 0.5)),
    p.PreviewFoothold(id="pv1", limb="limb_1", point_world_m=(0.1, -0.2, 0.0),
                      normal_world=(0.0, 0.0, 1.0)),
    p.JogLimb(id="j1", limb="limb_3", velocity_world_m_s=(0.0, 0.01, 0.02)),
    p.MoveBase(id="m1", displacement_world_m=(0.0, 0.05, 0.0), duration_s=3.0),
    p.Grip(id="g1", limb="limb_0"),
    p.Release(id="r1", limb="limb_0", override_min_grips=True),
    p.Stop(id="x1"),
    p.TorqueOff(id="o1", confirm=True),
    p.TorqueOn(id="o2"),
    p.RebootJoint(id="b1", joint="limb_2_wrist"),
    p.PullTest(id="pt1", limb="limb_1"),
    p.Heartbeat(id="h1"),
    p.SuggestFootholds(id="sf1", limb="limb_0", up_m=0.3, count=3),
    p.PlanClimb(id="pc1", goal_world_m=(0.0, 0.25, 0.43), max_steps=10),
    p.ExecutePlan(id="ex1", mode="step"),
    p.PlanControl(id="ct1", action="confirm"),
]
SERVER_SAMPLES: list[BaseModel] = [
    p.Welcome(session_id="abc", role="controller", telemetry_rate_hz=50.0),
    p.HelloRefused(code=p.RefusalCode.WRONG_VERSION, message="speak version 1"),
    p.LeaseState(role="observer", controlled=True, reason="someone else"),
    p.Ack(id="g1", command="grip", accepted=False, code="too_few_grips", message="2 left"),
    p.FootholdPreview(id="pv1", limb="limb_1", point_world_m=(0.1, -0.2, 0.0), reachable=True,
                      feasible=True, joint_positions_rad={"limb_1_yaw": 0.1},
                      graspability_score=91.0, graspable=True, stability_margin_m=0.05,
                      min_torque_margin_nm=1.2, torque_margins_nm={"limb_1_pitch1": 1.2}),
    p.Telemetry(seq=7, time_s=1.5, joints=_JOINTS, power_total_w=48.0,
                faults=(p.FaultReport(source="limb_0_wrist", code="overload", message="hot"),),
                T_world_base=((1.0, 0, 0, 0), (0, 1.0, 0, 0), (0, 0, 1.0, 0), (0, 0, 0, 1.0)),
                limbs=(p.LimbTelemetry(limb="limb_0", contact=True, grip="gripped",
                                       foot_world_m=(0.2, 0.2, 0.0)),),
                stability_margin_m=0.04,
                primitive=p.PrimitiveStatus(name="swing", limb="limb_0", progress=0.5),
                swing_limb="limb_0", controlled=True, last_event="stopped"),
    p.SimTruth(seq=3, time_s=1.5, sim_time_s=1.49, sim_lag_s=0.01, fallen=False,
               T_world_base=((1.0, 0, 0, 0), (0, 1.0, 0, 0), (0, 0, 1.0, 0), (0, 0, 0, 1.0)),
               grips=(p.SimGripTruth(limb="limb_0", state="gripped", foot_world_m=(0.2, 0.2, 0.0),
                                     force_world_n=(0.0, 1.0, 20.0), load_n=20.0,
                                     capacity_n=150.0, score=95.0, hold="sound"),),
               supply_power_w=30.0, joint_torques_nm={"limb_0_pitch1": 1.5},
               events=("limb_0 gripped",)),
    p.FootholdSuggestions(id="sf1", limb="limb_0", options=(p.SuggestedFoothold(
        point_world_m=(-0.27, 0.2, 0.3), normal_world=(0.0, -0.866, 0.5),
        graspability_score=96.0, progress_m=0.04, stability_margin_m=0.5,
        stability_after_m=0.55, min_torque_margin_nm=9.8, rank=0.9),)),
    p.ClimbPlan(id="pc1", goal_world_m=(0.0, 0.25, 0.43), steps=(
        p.PlannedStep(kind="swing", limb="limb_0", point_world_m=(-0.27, 0.2, 0.3),
                      normal_world=(0.0, -0.866, 0.5), stability_margin_m=0.5,
                      min_torque_margin_nm=9.8, graspability_score=96.0),
        p.PlannedStep(kind="base", displacement_world_m=(0.0, 0.02, 0.035))),
        remaining_m=0.26, stopped_because="ten steps planned"),
]


@pytest.fixture(scope="module")
def protocol_schema(shared_server: RunningServer) -> dict[str, Any]:
    document: dict[str, Any] = _get(shared_server, "/api/protocol/schema").json()
    return document


@pytest.mark.parametrize(("side", "union", "samples"), [
    ("client", p.ClientMessage, CLIENT_SAMPLES), ("server", p.ServerMessage, SERVER_SAMPLES)])
def test_the_protocol_schema_has_every_message_and_each_sample_validates(
        protocol_schema: dict[str, Any], side: str, union: Any,
        samples: list[BaseModel]) -> None:
    assert protocol_schema["protocol_version"] == p.PROTOCOL_VERSION
    schema = protocol_schema[side]
    Validator.check_schema(schema)
    types = _union_types(union)
    assert set(schema["discriminator"]["mapping"]) == set(types)
    branches = {}
    for branch in schema["oneOf"]:
        target = schema["$defs"][branch["$ref"].rsplit("/", 1)[1]]
        branches[target["properties"]["type"]["const"]] = target
    assert set(branches) == set(types)
    sampled = {type(sample).model_fields["type"].default: sample for sample in samples}
    assert set(sampled) == set(types), "a message type without a sample here: add one"
    validator = Validator(schema)
    for kind, sample in sampled.items():
        document = json.loads(p.encode(sample))
        errors = list(validator.iter_errors(document))
        assert not errors, f"{kind}: {errors[0].message} at {list(errors[0].path)}"
        assert types[kind].model_validate_json(p.encode(sample)) == sample


def test_the_protocol_schema_refuses_what_the_server_refuses(
        protocol_schema: dict[str, Any]) -> None:
    validator = Validator(protocol_schema["client"])
    good = json.loads(p.encode(CLIENT_SAMPLES[5]))  # a jog
    assert validator.is_valid(good)
    for bad in ({**good, "type": "dance"}, {**good, "extra": 1}, {**good, "limb": "limb_9"},
                {**good, "velocity_world_m_s": [0.0, 0.0, 0.2]},
                {k: v for k, v in good.items() if k != "id"}):
        assert not validator.is_valid(bad), bad
        with pytest.raises(p.ProtocolError):
            p.parse_client_message(json.dumps(bad))


def test_what_a_running_server_sends_matches_the_schema(
        shared_server: RunningServer, protocol_schema: dict[str, Any]) -> None:
    deadline = time.monotonic() + 30
    while shared_server.hub.last_telemetry is None and time.monotonic() < deadline:
        time.sleep(0.05)
    telemetry = shared_server.hub.last_telemetry
    assert telemetry is not None
    errors = list(Validator(protocol_schema["server"]).iter_errors(
        json.loads(p.encode(telemetry))))
    assert not errors, errors[0].message
