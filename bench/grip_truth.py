"""Grip truth benchmark: a scripted climb through the real server, bus and emulated chain.

Starts a simulated robot server in-process (uvicorn on 127.0.0.1, a free port), connects a
``ScriptClient`` as the controller and climbs ``--steps`` limb steps (release, swing 3 cm
up-slope, grip, the automatic pull test; a 3 cm base move after every four). It prints:

- the supply power per phase (stand, release, swing, grip, pull test, base move): median and
  peak of the telemetry's ``power_total_w`` (I²R + the work a driving motor delivers + standby
  at 12 V, from measured currents and velocities);
- the peak joint load per phase: the largest measured ``|torque| / stall torque`` and its joint;
- belief against truth: after each pull test, every grip's belief (``verified`` or not) against
  the world's (``gripped`` or not), and before it, what the bite alone said for the new grip;
- the prediction tolerance: the control's torque prediction (``StancePredictor``, the torque-aware
  split of ``robot.statics``) against the joint torques the servos measure, standing on four
  grips and at each pull test's end, as the largest absolute error [N·m] and as a share of the
  joint's stall torque.

    .venv/bin/python bench/grip_truth.py [--steps 20] [--wall flat|field] [--weak 0.0] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import socket
import statistics
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import uvicorn

from app import protocol as p
from app.server import ScriptClient, ServerSettings, create_app

INCLINE = math.radians(60.0)
UP = np.array([0.0, math.cos(INCLINE), math.sin(INCLINE)])
NORMAL = np.array([0.0, -math.sin(INCLINE), math.cos(INCLINE)])
GAIT = ("limb_1", "limb_0", "limb_2", "limb_3")


def start(flat: bool, weak: float, seed: int) -> tuple[uvicorn.Server, threading.Thread, Any, str]:
    """A simulated server on a free port; returns it, its thread, its app and the ws URL."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    settings = ServerSettings(
        sim=True, http_port=port, token="bench-token", flat_wall=flat,
        recordings_dir=Path(tempfile.mkdtemp(prefix="grip-truth-")), heartbeat_timeout_s=5.0,
        sim_release_closure=0.8, sim_weak_hold_fraction=weak, sim_weak_hold_seed=seed,
    )
    app = create_app(settings)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning", ws_ping_interval=None))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    while not server.started:
        if not thread.is_alive():
            raise SystemExit("the server failed to start")
        time.sleep(0.05)
    return server, thread, app, f"ws://127.0.0.1:{port}/ws"


class Climb:
    """The scripted climb and what it records."""

    def __init__(self, client: ScriptClient, app: Any) -> None:
        self.client = client
        self.system = app.state.robot._system  # white-box: truth and the predictor, for figures
        self.limits = self.system.predictor.torque_limits_nm
        self.power: dict[str, list[float]] = defaultdict(list)
        self.load: dict[str, tuple[float, str]] = {}
        self.agree_after = 0
        self.disagree_after: list[str] = []
        self.disagree_before = 0
        self.checks_before = 0
        self.errors_nm: list[float] = []
        self.errors_share: list[float] = []

    def note(self, phase: str, t: p.Telemetry) -> None:
        if t.power_total_w is not None:
            self.power[phase].append(t.power_total_w)
        for j in t.joints:
            if j.name in self.limits:
                share = abs(j.torque_nm) / self.limits[j.name]
                if share > self.load.get(phase, (0.0, ""))[0]:
                    self.load[phase] = (share, j.name)

    def watch(self, phase: str, until: Any, timeout_s: float = 90.0) -> p.Telemetry:
        deadline = time.monotonic() + timeout_s
        seq = -1
        frame = self.client.latest()
        while time.monotonic() < deadline:
            frame = self.client.latest()
            if frame.seq != seq:
                seq = frame.seq
                self.note(phase, frame)
                if until(frame):
                    return frame
            time.sleep(0.02)
        raise RuntimeError(f"timed out in {phase}: {frame.last_event}")

    def limb(self, t: p.Telemetry, name: str) -> p.LimbTelemetry:
        return next(x for x in t.limbs if x.limb == name)

    def predicted_vs_measured(self) -> None:
        """Prediction (verified stance) against the measured joint torques, now."""
        state = self.system.state()
        stance = list(state.gripping)
        if len(stance) < 3:
            return
        q = {limb.name: np.array([state.joints[j].position_rad for j in limb.joint_names])
             for limb in self.system.description.limbs}
        predicted = self.system.predictor.torques_nm(np.asarray(state.T_world_base), q, stance)
        for name, tau in predicted.items():
            error = abs(tau - state.joints[name].torque_nm)
            self.errors_nm.append(error)
            self.errors_share.append(error / self.limits[name])

    def send(self, command: p.Command) -> p.Ack:
        return self.client.send(command)

    def step(self, name: str) -> None:
        c = self.client
        self.send(p.SelectSwingLimb(id=c.next_id(), limb=name))
        ack = self.send(p.Release(id=c.next_id(), limb=name))
        if not ack.accepted:
            raise RuntimeError(f"release {name} refused: {ack.message}")
        released = self.watch("release", lambda t: self.limb(t, name).grip == "open"
                              and t.primitive is None)
        foot = np.asarray(self.limb(released, name).foot_world_m)
        for d in (0.03, 0.02, 0.04, 0.05, 0.01):
            target = tuple(foot + d * UP)
            preview = c.preview(p.PreviewFoothold(id=c.next_id(), limb=name,
                                                  point_world_m=target,
                                                  normal_world=tuple(NORMAL)))
            if preview.feasible:
                break
        else:
            raise RuntimeError(f"no feasible foothold for {name}")
        self.send(p.SetFoothold(id=c.next_id(), limb=name, point_world_m=target,
                                normal_world=tuple(NORMAL)))
        self.watch("swing", lambda t: t.primitive is not None, 10)
        self.watch("swing", lambda t: t.primitive is None)
        self.send(p.Grip(id=c.next_id(), limb=name))
        closed = self.watch("grip", lambda t: self.limb(t, name).grip in ("unverified",
                                                                         "slipped"))
        truth = self.system.world.grip_states()
        said = self.limb(closed, name).bite in ("weak", "firm")
        self.checks_before += 1
        self.disagree_before += int(said != (truth[name] == "gripped"))
        done = self.watch("pull_test", lambda t: self.limb(t, name).grip in ("verified",
                                                                            "slipped")
                          and t.primitive is None)
        truth = self.system.world.grip_states()
        for x in done.limbs:
            if (x.grip == "verified") == (truth[x.limb] == "gripped"):
                self.agree_after += 1
            else:
                self.disagree_after.append(f"{x.limb}: belief {x.grip}, truth {truth[x.limb]}")
        self.predicted_vs_measured()

    def move_base(self) -> None:
        c = self.client
        ack = self.send(p.MoveBase(id=c.next_id(), displacement_world_m=tuple(0.03 * UP)))
        if not ack.accepted:
            raise RuntimeError(f"base move refused: {ack.message}")
        self.watch("move_base", lambda t: t.primitive is not None, 10)
        self.watch("move_base", lambda t: t.primitive is None)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--wall", choices=("flat", "field"), default="flat")
    parser.add_argument("--weak", type=float, default=0.0, help="share of weak holds")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    server, thread, app, url = start(args.wall == "flat", args.weak, args.seed)
    client = ScriptClient(url, token="bench-token", name="bench")
    client.connect()
    started = time.monotonic()
    try:
        climb = Climb(client, app)
        climb.watch("start", lambda t: all(x.grip == "verified" for x in t.limbs)
                    and t.primitive is None, 120)
        climb.watch("stand", lambda t: len(climb.power["stand"]) > 100)
        climb.predicted_vs_measured()
        done = 0
        for k in range(args.steps):
            try:
                climb.step(GAIT[k % 4])
                done += 1
                if k % 4 == 3:
                    climb.move_base()
            except RuntimeError as exc:
                print(f"step {k + 1} stopped: {exc}", file=sys.stderr)
                break
    finally:
        client.close()
        server.should_exit = True
        thread.join(timeout=60)
    print(f"grip truth: {done} of {args.steps} limb steps on the {args.wall} wall "
          f"(weak holds {args.weak:.0%}, seed {args.seed}) in {time.monotonic() - started:.0f} s")
    print("supply power per phase [W] (I^2 R + standby at 12 V, from measured currents)")
    for phase in ("stand", "release", "swing", "grip", "pull_test", "move_base"):
        values = climb.power.get(phase)
        if values:
            print(f"  {phase:10s} median {statistics.median(values):5.1f}  "
                  f"peak {max(values):5.1f}  ({len(values)} frames)")
    print("peak joint load per phase (measured |torque| / stall torque)")
    for phase, (share, joint) in climb.load.items():
        print(f"  {phase:10s} {100 * share:5.1f} %  {joint}")
    total = climb.agree_after + len(climb.disagree_after)
    print(f"belief vs truth after each pull test: {climb.agree_after}/{total} grips agree"
          + (f"; disagreements: {climb.disagree_after}" if climb.disagree_after else ""))
    print(f"before the pull test (the bite alone): {climb.disagree_before}/"
          f"{climb.checks_before} new grips disagreed with the truth")
    if climb.errors_nm:
        print(f"prediction vs measured joint torque ({len(climb.errors_nm)} joint samples): "
              f"max {max(climb.errors_nm):.2f} N·m, p50 {statistics.median(climb.errors_nm):.2f}"
              f" N·m; max {100 * max(climb.errors_share):.1f} % of stall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
