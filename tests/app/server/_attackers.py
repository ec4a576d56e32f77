"""The attackers of ``test_attacks.py``, run as a process of their own (``python
_attackers.py HTTP_URL WS_URL TOKEN SECONDS``): outsiders do not share the server's interpreter,
so their own work must not count against the server. Prints the counts as JSON at the end."""

from __future__ import annotations

import contextlib
import json
import sys
import threading
import time

import httpx
import numpy as np
from websockets.sync.client import ClientConnection, connect

from app.protocol import PROTOCOL_VERSION

NESTED = "[" * 1000 + "]" * 1000


def _hello(**extra: object) -> str:
    return json.dumps({"type": "hello", "version": PROTOCOL_VERSION, **extra})


def _scan_bytes(seed: int) -> bytes:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.2, 0.2, size=(3000, 2))
    z = 0.01 * np.sin(20 * xy[:, 0]) + 0.002 * rng.standard_normal(3000)
    lines = [f"{x:.5f} {y:.5f} {zz:.5f}" for (x, y), zz in zip(xy, z, strict=True)]
    return ("\n".join(lines) + "\n").encode()


def _flood_rest(base: str, stop: threading.Event, counts: dict[str, int]) -> None:
    with httpx.Client(timeout=10) as http:
        while not stop.is_set():
            with contextlib.suppress(httpx.HTTPError):
                http.get(base + "/api/terrain/map?max_points=2000000")  # the attack
                http.get(base + "/api/terrain/map")
                http.get(base + "/api/status")
                counts["rest"] += 3


def _flood_frames(url: str, stop: threading.Event, counts: dict[str, int]) -> None:
    frames = [NESTED, '{"type": "grip"', "x" * 16000, '{"type": "stop", "id": 5}',
              json.dumps({"type": "hello", "version": PROTOCOL_VERSION, "token": "wrong-guess"})]
    while not stop.is_set():
        with contextlib.suppress(Exception), connect(url, open_timeout=5, max_size=2**24) as ws:
            ws.send(_hello(client="fuzzer"))
            ws.recv(timeout=5)
            for i in range(200):
                if stop.is_set():
                    break
                ws.send(frames[i % len(frames)])
                counts["frames"] += 1


def _flood_big_frames(url: str, stop: threading.Event, counts: dict[str, int]) -> None:
    while not stop.is_set():
        with contextlib.suppress(Exception), connect(url, open_timeout=5, max_size=2**24) as ws:
            ws.send(b"\0" * (16 << 20))
            counts["big"] += 1


def _flood_connections(url: str, stop: threading.Event, counts: dict[str, int]) -> None:
    held: list[ClientConnection] = []
    while not stop.is_set():
        try:
            ws = connect(url, open_timeout=5, ping_interval=None)
            ws.send(_hello(client="crowd"))
            held.append(ws)
            counts["connections"] += 1
        except Exception:
            time.sleep(0.05)
        if len(held) > 40:
            held.pop(0).close()
    for ws in held:
        ws.close()


def _flood_uploads(base: str, token: str, stop: threading.Event, counts: dict[str, int]) -> None:
    scan = _scan_bytes(7)
    with httpx.Client(timeout=30) as http:
        while not stop.is_set():
            with contextlib.suppress(httpx.HTTPError):
                http.post(base + "/api/terrain?filename=flood.xyz", content=scan,
                          headers={"Authorization": f"Bearer {token}"})
                counts["uploads"] += 1
            stop.wait(0.2)


def main() -> None:
    http_url, ws_url, token, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
    stop = threading.Event()
    counts = {"rest": 0, "frames": 0, "big": 0, "connections": 0, "uploads": 0}
    jobs = [(_flood_rest, (http_url,)), (_flood_rest, (http_url,)), (_flood_frames, (ws_url,)),
            (_flood_big_frames, (ws_url,)), (_flood_connections, (ws_url,)),
            (_flood_uploads, (http_url, token))]
    threads = [threading.Thread(target=target, args=(*args, stop, counts), daemon=True)
               for target, args in jobs]
    for thread in threads:
        thread.start()
    print("started", flush=True)
    time.sleep(seconds)
    stop.set()
    for thread in threads:
        thread.join(timeout=30)
    print(json.dumps(counts), flush=True)


if __name__ == "__main__":
    main()
