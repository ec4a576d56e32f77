"""Belief against truth through the real server and bus on the emulated chain (issue #11).

The robot's control sees only servo readings; the simulated world (``robot.sim``) is the truth,
read here white-box from the server's simulated system (``world.grip_states()``). One server
per wall, shared by the tests of this module:

- on the scored synthetic field, a grip on rock scoring below 50 bites (the palm touches) but
  its pull test fails: it is never counted as holding, and a release that would then leave too
  little verified support is refused with the reason;
- on a flat wall with seeded hidden weak holds, a hold that fails mid-climb is detected: the
  robot freezes with every other grip closed, and the slip is in telemetry and the recording;
- on a sound flat wall, over a scripted climb of 20 limb steps, belief and truth agree on every
  grip after each pull test (the disagreements before it are counted), and standing on four
  grips the supply power is in the paper's 5-30 W band; pushing the base up draws more than
  standing (the phases on three grips draw more still: printed, see the module's test).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np
import pytest

from app import protocol as p
from app.recording import read_session
from app.server import ScriptClient
from graspability import WallFrame, synthetic_scan_origin, synthetic_test_field, write_pcd

RunningServer = Any  # conftest.RunningServer (conftest modules cannot be imported)

pytestmark = pytest.mark.slow

INCLINE = math.radians(60.0)
UP_SLOPE = np.array([0.0, math.cos(INCLINE), math.sin(INCLINE)])
NORMAL = np.array([0.0, -math.sin(INCLINE), math.cos(INCLINE)])
GAIT = ("limb_1", "limb_0", "limb_2", "limb_3")
HOLDING = "verified"


def _limb(t: p.Telemetry, limb: str) -> p.LimbTelemetry:
    return next(x for x in t.limbs if x.limb == limb)


def _idle(t: p.Telemetry) -> bool:
    return t.primitive is None


def _world(server: RunningServer) -> Any:
    return server.robot._system.world  # the truth: read by the test, never by the control


@dataclass
class ClimbLog:
    """What a scripted climb saw: per step, belief against truth and the power by phase."""

    steps: int = 0
    pull_tests: int = 0
    agree_after: int = 0
    disagree_after: list[str] = field(default_factory=list)
    disagree_before: int = 0
    power_w: dict[str, list[float]] = field(default_factory=dict)

    def note_power(self, phase: str, t: p.Telemetry) -> None:
        if t.power_total_w is not None:
            self.power_w.setdefault(phase, []).append(t.power_total_w)


def _watch(client: ScriptClient, log: ClimbLog, phase: str,
           until: Callable[[p.Telemetry], bool], timeout_s: float) -> p.Telemetry:
    """Wait for ``until`` while noting the power of every frame under ``phase``."""
    deadline = time.monotonic() + timeout_s
    frame = client.latest()
    seq = -1
    while time.monotonic() < deadline:
        frame = client.latest()
        if frame.seq != seq:
            seq = frame.seq
            log.note_power(phase, frame)
            if until(frame):
                return frame
        time.sleep(0.02)
    raise AssertionError(f"timed out in {phase}: {frame.last_event!r}, primitive "
                         f"{frame.primitive}, limbs {[(x.limb, x.grip) for x in frame.limbs]}")


def _step_limb(client: ScriptClient, server: RunningServer, log: ClimbLog, limb: str,
               distance_m: float = 0.03, *, retries: int = 0) -> p.Telemetry:
    """Release, swing ``distance_m`` up-slope, grip; compare belief and truth around the pull
    test. A grip that holds nothing (belief ``slipped``) is released and placed again up to
    ``retries`` times, as an operator would. Returns the telemetry after the last pull test."""
    done = _one_step(client, server, log, limb, distance_m)
    for attempt in range(retries):
        if _limb(done, limb).grip == HOLDING:
            break
        done = _one_step(client, server, log, limb, distance_m + 0.01 * (attempt + 1))
    return done


def _one_step(client: ScriptClient, server: RunningServer, log: ClimbLog, limb: str,
              distance_m: float) -> p.Telemetry:
    assert client.send(p.SelectSwingLimb(id=client.next_id(), limb=limb)).accepted
    released = None
    for _ in range(3):  # a bus stall on a loaded host freezes a release (it closes again)
        ack = client.send(p.Release(id=client.next_id(), limb=limb))
        if not ack.accepted and ack.code == "fault":
            _watch(client, log, "release", lambda t: not t.faults and _idle(t), 60)
            continue
        assert ack.accepted, ack
        _watch(client, log, "release",
               lambda t: _limb(t, limb).grip in ("opening", "open") or bool(t.faults), 10)
        frame = _watch(client, log, "release", lambda t: _idle(t) and not t.faults and (
            _limb(t, limb).grip in ("open", "verified", "unverified")), 60)
        if _limb(frame, limb).grip == "open":
            released = frame
            break
    assert released is not None, f"{limb} could not be released"
    foot = np.asarray(_limb(released, limb).foot_world_m)
    chosen = None
    why = []
    for d in (distance_m, 0.02, 0.04, 0.01):
        target = foot + d * UP_SLOPE
        preview = client.preview(p.PreviewFoothold(
            id=client.next_id(), limb=limb, point_world_m=tuple(target),
            normal_world=tuple(NORMAL)))
        if preview.feasible:
            chosen = target
            break
        why.append(f"{100 * d:.0f} cm: {preview.code} {preview.message}")
    assert chosen is not None, (f"no feasible foothold up-slope of {limb} after {log.steps} "
                                f"steps: {'; '.join(why)}")
    ack = client.send(p.SetFoothold(id=client.next_id(), limb=limb,
                                    point_world_m=tuple(chosen), normal_world=tuple(NORMAL)))
    assert ack.accepted, ack
    _watch(client, log, "swing", lambda t: t.primitive is not None, 10)
    _watch(client, log, "swing", _idle, 60)
    assert client.send(p.Grip(id=client.next_id(), limb=limb)).accepted
    closed = _watch(client, log, "grip",
                    lambda t: _limb(t, limb).grip in ("unverified", "slipped"), 60)
    truth = _world(server).grip_states()
    provisional = _limb(closed, limb).bite in ("weak", "firm")  # what the bite alone says
    log.disagree_before += int(provisional != (truth[limb] == "gripped"))
    done = _watch(client, log, "pull_test",
                  lambda t: _limb(t, limb).grip in ("verified", "slipped") and _idle(t), 60)
    truth = _world(server).grip_states()
    log.steps += 1
    if _limb(done, limb).pull_test is None:
        return done  # closed on nothing: no pull test ran, nothing to check after it
    log.pull_tests += 1
    for x in done.limbs:
        if (x.grip == HOLDING) == (truth[x.limb] == "gripped"):
            log.agree_after += 1
        else:
            log.disagree_after.append(f"step {log.steps} {x.limb}: {x.grip} / {truth[x.limb]}")
    return done


def _move_base(client: ScriptClient, log: ClimbLog, distance_m: float = 0.03) -> p.Telemetry:
    ack = client.send(p.MoveBase(id=client.next_id(),
                                 displacement_world_m=tuple(distance_m * UP_SLOPE)))
    assert ack.accepted, ack
    _watch(client, log, "move_base", lambda t: t.primitive is not None, 10)
    return _watch(client, log, "move_base", _idle, 60)


def _field_with_a_smooth_ledge(path: Any) -> Any:
    """The synthetic field with a band of rock ground smooth, 12 mm proud of the wall, just
    up-slope of where the front feet start (t from 0.29 to 0.45 m): on the built-in field
    every palm-sized patch has some rock scoring 50 or more; on the ledge about half of them
    have none (the spines find nothing to hook into). A ledge 3 cm proud was out of the front
    limb's reach."""
    wall = WallFrame(60.0)
    points = synthetic_test_field(incline_deg=60.0).astype(float)
    on_wall = np.array([wall.to_wall(point) for point in points])
    ledge = (on_wall[:, 1] > 0.29) & (on_wall[:, 1] < 0.45)
    on_wall[ledge, 2] = 0.012
    smoothed = np.array([wall.from_wall(point) for point in on_wall])
    return write_pcd(smoothed.astype(np.float32), path,
                     viewpoint_m=synthetic_scan_origin(60.0))


def _connect(client_factory: Callable[..., ScriptClient], server: RunningServer) -> ScriptClient:
    client = client_factory(server, token=server.token, name="grip-truth")
    assert client.role == "controller"
    client.wait_for(lambda t: all(x.grip == HOLDING for x in t.limbs) and _idle(t),
                    timeout_s=90)
    return client


def test_a_grip_below_50_is_never_counted_and_the_release_it_would_need_is_refused(
    module_server_factory: Callable[..., RunningServer],
    client_factory: Callable[..., ScriptClient], tmp_path_factory: pytest.TempPathFactory,
) -> None:
    terrain = _field_with_a_smooth_ledge(tmp_path_factory.mktemp("ledge") / "ledge.pcd")
    server = module_server_factory("field", terrain_path=terrain, flat_wall=False,
                                   sim_release_closure=0.8,
                                   heartbeat_timeout_s=5.0)
    client = _connect(client_factory, server)
    log = ClimbLog()
    limb = "limb_0"
    assert client.send(p.SelectSwingLimb(id=client.next_id(), limb=limb)).accepted
    assert client.send(p.Release(id=client.next_id(), limb=limb)).accepted
    released = _watch(client, log, "release",
                      lambda t: _limb(t, limb).grip == "open" and _idle(t), 60)
    foot = np.asarray(_limb(released, limb).foot_world_m)
    terrain = httpx.get(f"{server.http_url}/api/terrain/map", timeout=30).json()
    points = np.asarray(terrain["points_m"], dtype=float)
    score = np.asarray(terrain["score"], dtype=float)
    offset = points - foot
    distance = np.linalg.norm(offset, axis=1)
    near = np.flatnonzero((distance < 0.12) & (score < 50))
    # the grip's rule: the best score within the palm's search radius (15 mm) must be < 50
    poor = [i for i in near
            if score[np.linalg.norm(points - points[i], axis=1) < 0.015].max() < 50]
    poor.sort(key=lambda i: distance[i])
    chosen = None
    refusals: dict[str, int] = {}
    for point in points[poor][:80]:
        preview = client.preview(p.PreviewFoothold(
            id=client.next_id(), limb=limb, point_world_m=tuple(point),
            normal_world=tuple(NORMAL)))
        if preview.feasible and preview.graspability_score is not None \
                and preview.graspability_score < 50:
            chosen = point
            break
        why = f"{preview.code} {preview.graspability_score}"
        refusals[why] = refusals.get(why, 0) + 1
    assert chosen is not None, (f"{refusals}; "
        f"no reachable foothold scoring below 50 ({len(poor)} tried; {len(near)} points "
        f"< 50 within 12 cm of {len(np.flatnonzero(distance < 0.12))}, scores there "
        f"{np.percentile(score[distance < 0.12], [0, 10, 50]).tolist()})")
    assert client.send(p.SetFoothold(id=client.next_id(), limb=limb,
                                     point_world_m=tuple(chosen),
                                     normal_world=tuple(NORMAL))).accepted
    _watch(client, log, "swing", lambda t: t.primitive is not None, 10)
    _watch(client, log, "swing", _idle, 60)
    assert client.send(p.Grip(id=client.next_id(), limb=limb)).accepted
    counted: list[str] = []

    def settled(t: p.Telemetry) -> bool:
        counted.append(_limb(t, limb).grip)
        return _limb(t, limb).grip == "slipped" and _idle(t)

    done = client.wait_for(settled, timeout_s=60)
    assert HOLDING not in counted  # never, in any frame, counted as holding
    assert _world(server).grip_states()[limb] != "gripped"  # the world agrees: no hold
    reason = _limb(done, limb).grip_reason
    assert "closed on nothing" in reason or "pull test failed" in reason, reason
    assert done.stability_margin_m is None or done.stability_margin_m > 0  # three others hold
    # a release of another limb would leave two verified grips: refused, saying why
    assert client.send(p.SelectSwingLimb(id=client.next_id(), limb="limb_1")).accepted
    refused = client.send(p.Release(id=client.next_id(), limb="limb_1"))
    assert not refused.accepted and refused.code in ("too_few_grips", "stability"), refused
    assert "limb_2" in refused.message and "limb_3" in refused.message
    assert _limb(client.latest(), "limb_1").grip == HOLDING  # nothing moved


@pytest.mark.e2e  # opt-in: ~2 min of real time; green on 2026-12-18 at load 2-6, twice
def test_a_weak_hold_that_fails_mid_climb_is_detected_and_the_robot_holds(
    module_server_factory: Callable[..., RunningServer], client_factory: Callable[..., ScriptClient]
) -> None:
    server = module_server_factory("weak", flat_wall=True, sim_release_closure=0.8,
                                   heartbeat_timeout_s=5.0, sim_weak_hold_fraction=0.35,
                                   sim_weak_hold_seed=7)
    client = _connect(client_factory, server)
    log = ClimbLog()
    detected = None
    for step in range(16):
        limb = GAIT[step % 4]
        try:
            _step_limb(client, server, log, limb)
            if step % 4 == 3:
                _move_base(client, log)
        except AssertionError:
            pass  # a refusal or a stop because a grip let go: look at what the robot says
        frame = client.latest()
        slipped = [f for f in frame.faults if f.code == "grip_slipped"]
        if slipped:
            detected = (frame, slipped[0])
            break
        for x in frame.limbs:  # a hold that failed its pull test: place that limb again
            if x.grip == "slipped" and _idle(frame):
                try:
                    _step_limb(client, server, log, x.limb, distance_m=0.05)
                except AssertionError:
                    pass
    assert detected is not None, "no hold failed in 16 steps (seed 7, 35 % weak holds)"
    frame, fault = detected
    failed = fault.source
    assert "grip slipped" in fault.message and "re-grip" in fault.message
    # frozen: the motion stopped; a gripper that was opening closes again, then nothing moves;
    # no other gripper opened (a grip whose pull test had failed stays closed, and slipped)
    after = client.wait_for(_idle, timeout_s=30)
    assert _limb(after, failed).grip == "slipped"
    for x in after.limbs:
        if x.limb != failed:
            assert x.grip not in ("open", "opening", "closing"), (x.limb, x.grip, x.grip_reason)
            if _limb(frame, x.limb).grip == "verified":
                assert x.grip == "verified", (x.limb, x.grip, x.grip_reason)
    assert not client.send(p.MoveBase(id=client.next_id(),
                                      displacement_world_m=tuple(0.01 * UP_SLOPE))).accepted
    truth = _world(server).grip_states()
    assert truth[failed] == "slipped", (fault.message, truth, _world(server).events)
    server.stop()
    recorded = set()
    for topic, _, message in read_session(server.session_file()):
        if topic in ("/telemetry", "/faults") and any(
            f.get("code") == "grip_slipped" and f.get("source") == failed
            for f in message.get("faults", ())
        ):
            recorded.add(topic)
    assert "/telemetry" in recorded, "the slip is not in the recording"


@pytest.mark.e2e  # opt-in: ~2.5 min of real time; green on 2026-12-18 at load 4-6
def test_belief_and_truth_agree_after_every_pull_test_over_twenty_steps(
    module_server_factory: Callable[..., RunningServer], client_factory: Callable[..., ScriptClient]
) -> None:
    server = module_server_factory("sound", flat_wall=True, sim_release_closure=0.8,
                                   heartbeat_timeout_s=5.0)
    client = _connect(client_factory, server)
    log = ClimbLog()
    _watch(client, log, "stand", lambda t: len(log.power_w.get("stand", ())) > 50, 30)
    for step in range(20):
        _step_limb(client, server, log, GAIT[step % 4], retries=2)
        if step % 4 == 3:
            _move_base(client, log)
    assert log.steps >= 20 and log.pull_tests >= 20
    assert log.disagree_after == [], log.disagree_after
    assert log.agree_after == 4 * log.pull_tests
    print(f"belief/truth: {log.agree_after} grip checks agree after the pull tests, "
          f"{log.disagree_before} disagreed before them")
    stand = np.array(log.power_w["stand"])
    assert 5.0 <= float(np.median(stand)) <= 30.0, stand
    base = np.array(log.power_w["move_base"])
    print("supply power by phase [W]: " + ", ".join(
        f"{phase} median {np.median(w):.1f} peak {np.max(w):.1f}"
        for phase, w in log.power_w.items()))
    # pushing the base up the wall the stance servos do work against gravity: the draw rises
    # above standing (the work of ~9.5 kg raised at 4 cm/s, through the reducers)
    assert float(np.percentile(base, 90)) > float(np.median(stand)) + 2.0, (base, stand)
    assert all(5.0 <= float(np.median(w)) <= 30.0 for w in log.power_w.values()), log.power_w
