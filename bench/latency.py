"""Server latency and rates, measured on loopback against the simulated robot (prints figures).

- command -> bus: a ``jog_limb`` sent over ``/ws`` until the emulated servo's Goal Position
  register changes (the bus thread has written it), p50/p99 [ms];
- command -> ack: round trip of a robot command (``select_swing_limb``) over ``/ws`` [ms];
- telemetry rate at a client [Hz] and the control loop's rate meanwhile [Hz].

Run: ``.venv/bin/python bench/latency.py [--samples 200] [--seconds 10] [--synthetic]``.
The server runs in this process (uvicorn in a thread, as in the tests) on 127.0.0.1, so the
client, the emulated chain and the server share one interpreter lock: the figures are an upper
bound on what the server alone costs. (With the server in a process of its own and the chain in
the benchmark's, the benchmark's client threads starved the chain on this loaded 2-core machine.)
An empty 200 Hz loop in a process of its own (``bench/_host.py``) runs beside each phase and is
printed with it: the host's pauses, which no code in it can hide, set a floor under every p99.
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import uvicorn
from _host import HostProbe, describe
from _stats import percentile
from fastapi import FastAPI

from app import protocol as p
from app.server import ScriptClient, ServerSettings, create_app
from app.server._robot_link import RobotLink
from robot.sim import EmulatedChain

TOKEN = "bench-token-0000"
UP = np.array([0.0, math.cos(math.radians(60.0)), math.sin(math.radians(60.0))])


def _serve(settings: ServerSettings,
           sock: socket.socket) -> tuple[uvicorn.Server, threading.Thread, FastAPI]:
    app = create_app(settings)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=settings.http_port,
                                           log_level="warning", ws_ping_interval=None))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 120
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            sys.exit("server failed to start")
        time.sleep(0.05)
    return server, thread, app


def _goal_ticks(chain: EmulatedChain, ids: list[int]) -> tuple[int, ...]:
    return tuple(chain.register(i, "Goal_Position") for i in ids)


def command_to_bus(client: ScriptClient, app: FastAPI, samples: int) -> list[float]:
    """Latency [s] from sending a jog to the bus writing a new goal to the emulated servos."""
    robot: RobotLink = app.state.robot
    chain = robot.chain
    assert chain is not None, "the benchmark needs the simulated robot"
    ids = [robot.description.motor_specs()[f"limb_0_{j}"].id for j in ("yaw", "pitch1", "pitch2")]
    assert client.send(p.SelectSwingLimb(id=client.next_id(), limb="limb_0")).accepted
    ack = client.send(p.Release(id=client.next_id(), limb="limb_0"))
    if not ack.accepted:
        sys.exit(f"release refused: {ack.message}")
    client.wait_for(lambda t: next(x for x in t.limbs if x.limb == "limb_0").grip == "open"
                    and (t.primitive is None or t.primitive.progress >= 1.0), timeout_s=180)
    latencies = []
    for i in range(samples):
        settled = _goal_ticks(chain, ids)
        stable_since = time.perf_counter()
        while time.perf_counter() - stable_since < 0.03:  # goals unchanged for 30 ms
            now = _goal_ticks(chain, ids)
            if now != settled:
                settled, stable_since = now, time.perf_counter()
            time.sleep(0.001)
        sign = 1.0 if i % 2 == 0 else -1.0
        jog = p.JogLimb(id=client.next_id(), limb="limb_0",
                        velocity_world_m_s=tuple(sign * 0.049 * UP))
        sent = time.perf_counter()
        client.send_nowait(jog)  # the ack is awaited after the bus has the goal
        while _goal_ticks(chain, ids) == settled:
            if time.perf_counter() - sent > 1.0:
                sys.exit(f"jog {i} never reached the bus: {client.wait_ack(jog.id)}")
            time.sleep(0.0005)
        latencies.append(time.perf_counter() - sent)
        ack = client.wait_ack(jog.id)
        if not ack.accepted:
            sys.exit(f"jog refused: {ack.code}: {ack.message}")
        client.send(p.JogLimb(id=client.next_id(), limb="limb_0", velocity_world_m_s=(0, 0, 0)))
    return latencies


def command_to_ack(client: ScriptClient, samples: int) -> list[float]:
    """Round trip [s] of a command that reaches ``RobotSystem.submit``."""
    out = []
    for _ in range(samples):
        command = p.SelectSwingLimb(id=client.next_id(), limb="limb_0")
        start = time.perf_counter()
        client.send(command)
        out.append(time.perf_counter() - start)
    return out


def rates(client: ScriptClient, app: FastAPI, seconds: float) -> tuple[float, float]:
    """(telemetry frames per second at the client, control loop cycles per second)."""
    robot: RobotLink = app.state.robot
    first_seq, start = robot.state().sequence, time.monotonic()
    received = client.telemetry_received
    time.sleep(seconds)
    elapsed = time.monotonic() - start
    return ((client.telemetry_received - received) / elapsed,
            (robot.state().sequence - first_seq) / elapsed)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--synthetic", action="store_true",
                        help="simulate the scored synthetic field instead of a flat wall")
    args = parser.parse_args()
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    with tempfile.TemporaryDirectory() as folder:
        # a 2 s heartbeat timeout: on a loaded host a stalled heartbeat thread would otherwise
        # end the run with a (correct) stop in the middle of the release
        settings = ServerSettings(sim=True, http_port=port, token=TOKEN,
                                  flat_wall=not args.synthetic, recordings_dir=Path(folder),
                                  heartbeat_timeout_s=2.0)
        server, thread, app = _serve(settings, sock)
        client = ScriptClient(f"ws://127.0.0.1:{port}/ws", token=TOKEN, name="bench")
        watcher = ScriptClient(f"ws://127.0.0.1:{port}/ws", name="watcher", heartbeat_s=None)
        try:
            client.connect()
            watcher.connect()
            print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
            with HostProbe() as probe:
                telemetry_hz, loop_hz = rates(watcher, app, args.seconds)
            print(describe(probe.figures))
            robot_rate = app.state.robot.control_rate_hz
            print(f"telemetry at a client: {telemetry_hz:.1f} Hz "
                  f"(set {settings.telemetry_rate_hz:g}), control loop meanwhile: "
                  f"{loop_hz:.1f} Hz (set {robot_rate:g})")
            acks = command_to_ack(client, args.samples)
            print(f"command -> ack (select_swing_limb, n={len(acks)}): "
                  f"p50 {1e3 * percentile(acks, 50):.2f} ms, "
                  f"p99 {1e3 * percentile(acks, 99):.2f} ms")
            with HostProbe() as probe:
                bus = command_to_bus(client, app, args.samples)
            print(describe(probe.figures))
            print(f"command -> bus (jog_limb to Goal Position written, n={len(bus)}): "
                  f"p50 {1e3 * percentile(bus, 50):.2f} ms, "
                  f"p99 {1e3 * percentile(bus, 99):.2f} ms, max {1e3 * max(bus):.2f} ms")
            telemetry_hz, loop_hz = rates(watcher, app, args.seconds)
            print(f"after the jogs: telemetry {telemetry_hz:.1f} Hz, control loop {loop_hz:.1f} Hz")
            print(f"load average at the end: {os.getloadavg()[0]:.2f}")
        finally:
            client.close()
            watcher.close()
            server.should_exit = True
            thread.join(timeout=60)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
