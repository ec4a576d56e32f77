"""The attacks of issue #9, run from outside against a real uvicorn on 127.0.0.1.

Each test is one attack an outsider (or a web page in the operator's browser) made on the server
or the console; it asserts what the server does now: refuses before doing the work, never leaks
the token, never crashes, and never lets the robot stop by starving the controller's heartbeat.
"""

from __future__ import annotations

import contextlib
import json
import logging
import multiprocessing
import socket
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

from app import protocol as p
from app.recording import read_session
from app.server import ScriptClient

RunningServer = Any  # conftest.RunningServer
Factory = Callable[..., Any]

EVIL = "http://evil.example"
NESTED = "[" * 1000 + "]" * 1000


def _hello(token: str | None = None, **extra: Any) -> str:
    message: dict[str, Any] = {"type": "hello", "version": p.PROTOCOL_VERSION, **extra}
    if token is not None:
        message["token"] = token
    return json.dumps(message)


def _raw(server: RunningServer, **kwargs: Any) -> ClientConnection:
    return connect(server.ws_url, open_timeout=10, max_size=2**24, **kwargs)


def _auth(server: RunningServer) -> dict[str, str]:
    return {"Authorization": f"Bearer {server.token}"}


def _status(exc: InvalidStatus) -> int:
    return int(exc.response.status_code)


# ---------------------------------------------------------------- Origin and Host


def test_a_foreign_origin_is_refused_on_the_servers_websocket(shared_server: RunningServer) -> None:
    with pytest.raises(InvalidStatus) as refused:
        _raw(shared_server, origin=EVIL).close()  # type: ignore[arg-type]
    assert _status(refused.value) == 403
    # the console's own origin (default) and the server's own page are welcome
    for origin in ("http://127.0.0.1:8080", shared_server.http_url):
        with _raw(shared_server, origin=origin) as ws:  # type: ignore[arg-type]
            ws.send(_hello())
            assert p.parse_server_message(ws.recv(timeout=10)).type == "welcome"


def _handshake_status(server: RunningServer, host: str) -> bytes:
    """The status line the server answers a WebSocket handshake naming ``host`` with (what a
    DNS-rebinding page's browser sends: the attacker's name for our address)."""
    port = int(server.http_url.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall((f"GET /ws HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\n"
                      "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                      "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        return sock.recv(4096).split(b"\r\n", 1)[0]


def test_a_wrong_host_is_refused_dns_rebinding(shared_server: RunningServer) -> None:
    port = shared_server.http_url.rsplit(":", 1)[1]
    assert b" 101 " in _handshake_status(shared_server, f"127.0.0.1:{port}")
    for host in ("evil.example:8000", f"evil.example:{port}", "127.0.0.1:1"):
        status_line = _handshake_status(shared_server, host)
        assert b" 403 " in status_line or b" 400 " in status_line, (host, status_line)
    response = httpx.get(shared_server.http_url + "/api/status",
                         headers={"Host": "evil.example"}, timeout=10)
    assert response.status_code in (400, 403)
    assert "robot_running" not in response.text


def test_a_foreign_origin_cannot_upload(shared_server: RunningServer) -> None:
    response = httpx.post(shared_server.http_url + "/api/terrain?filename=a.xyz",
                          content=b"0 0 0\n", timeout=10,
                          headers={**_auth(shared_server), "Origin": EVIL})
    assert response.status_code == 403


# ---------------------------------------------------------------- secrets and recordings


def _session_messages(path: Path) -> list[tuple[str, dict[str, Any]]]:
    return [(topic, message) for topic, _, message in read_session(path)]


def test_the_token_never_reaches_the_recording(server_factory: Factory) -> None:
    server = server_factory()
    token = server.token
    with _raw(server) as ws:  # a hello with one unknown field: invalid, recorded
        ws.send(_hello(token, colour="red"))
        assert p.parse_server_message(ws.recv(timeout=10)).type == "hello_refused"
    with _raw(server) as ws:  # not JSON at all, with the token inside
        ws.send('{"type": "hello", "token": "' + token + '", ')
        ws.recv(timeout=10)
    client = ScriptClient(server.ws_url, token=token, name="operator")
    client.connect()
    try:  # after hello: an invalid take_control and a malformed frame carrying the token
        client.send_raw(json.dumps({"type": "take_control", "id": "t1", "token": token,
                                    "x": 1}), message_id="t1")
        client.send_raw("{'token': '" + token + "'", message_id=None)
    finally:
        client.close()
    server.stop()
    path = server.session_file()
    assert stat.S_IMODE(path.stat().st_mode) & 0o077 == 0, oct(path.stat().st_mode)
    messages = _session_messages(path)
    invalid = [m for topic, m in messages if topic == "/client/invalid"]
    assert len(invalid) >= 4, invalid
    assert all(token not in json.dumps(m) for _, m in messages)
    assert any("redacted" in m["raw"] for m in invalid), invalid


def test_recording_list_and_download_need_the_token(shared_server: RunningServer) -> None:
    url = shared_server.http_url + "/api/recordings"
    assert httpx.get(url, timeout=10).status_code == 401
    listing = httpx.get(url, headers=_auth(shared_server), timeout=10)
    assert listing.status_code == 200
    name = listing.json()[0]["name"]
    assert httpx.get(f"{url}/{name}", timeout=10).status_code == 401


def test_symlinks_in_the_recordings_folder_are_not_served(shared_server: RunningServer,
                                                          tmp_path: Path) -> None:
    outside = tmp_path / "secret.txt"
    outside.write_text("the operator's private file")
    folder = shared_server.recordings_dir
    (folder / "x.mcap").symlink_to(outside)
    (folder / "dangling.mcap").symlink_to(tmp_path / "gone")
    try:
        url = shared_server.http_url + "/api/recordings"
        listing = httpx.get(url, headers=_auth(shared_server), timeout=10)
        assert listing.status_code == 200
        names = {f["name"] for f in listing.json()}
        assert "x.mcap" not in names and "dangling.mcap" not in names
        assert len(names) == 1
        for name in ("x.mcap", "dangling.mcap"):
            response = httpx.get(f"{url}/{name}", headers=_auth(shared_server), timeout=10)
            assert response.status_code == 404
            assert "private" not in response.text
    finally:
        (folder / "x.mcap").unlink()
        (folder / "dangling.mcap").unlink()


def test_the_live_session_file_is_served_as_written_so_far(shared_server: RunningServer,
                                                           tmp_path: Path) -> None:
    url = shared_server.http_url + "/api/recordings"
    name = httpx.get(url, headers=_auth(shared_server), timeout=10).json()[0]["name"]
    sizes = []
    for i in range(3):
        time.sleep(0.7)  # telemetry keeps the file growing while it is downloaded
        response = httpx.get(f"{url}/{name}", headers=_auth(shared_server), timeout=30)
        assert response.status_code == 200
        assert int(response.headers["content-length"]) == len(response.content)
        copy = tmp_path / f"copy{i}.mcap"
        copy.write_bytes(response.content)
        topics = {topic for topic, _ in _session_messages(copy)}
        assert {"/session", "/telemetry"} <= topics
        sizes.append(len(response.content))
    assert sizes[0] <= sizes[1] <= sizes[2]


# ---------------------------------------------------------------- frame size and nesting


def test_a_frame_over_the_limit_is_refused_by_the_transport(shared_server: RunningServer) -> None:
    invalid_before = shared_server.hub.frames_refused
    with _raw(shared_server) as ws:
        ws.send("x" * (1 << 20))  # 1 MiB before hello
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(timeout=10)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009
    assert shared_server.hub.frames_refused == invalid_before  # the app never read it


def test_deep_nesting_gets_one_typed_refusal_before_hello(shared_server: RunningServer,
                                                          caplog: pytest.LogCaptureFixture) -> None:
    with _raw(shared_server) as ws:
        ws.send(NESTED)
        refusal = p.parse_server_message(ws.recv(timeout=10))
        assert isinstance(refusal, p.HelloRefused) and refusal.code == "malformed"
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(timeout=10)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == p.CLOSE_REFUSED
    assert not any(r.exc_info for r in caplog.records), "a traceback was logged"


def test_deep_nesting_after_hello_is_refused_and_the_controller_keeps_control(
        server: RunningServer, client_factory: Factory) -> None:
    operator = client_factory(server, token=server.token, name="operator")
    ack = operator.send_raw(NESTED, message_id=None)
    assert not ack.accepted and ack.code == "malformed"
    nested_object = '{"type": "grip", "id": "n1", "limb": ' + NESTED + "}"
    ack = operator.send_raw(nested_object, message_id=None)  # too deep to read its id
    assert not ack.accepted and ack.code in ("malformed", "invalid_value")
    assert operator.send(p.Heartbeat(id=operator.next_id())).accepted
    assert server.hub.lease.holder is not None and operator.role == "controller"


def test_confirm_must_be_strictly_true(server: RunningServer, client_factory: Factory) -> None:
    operator = client_factory(server, token=server.token, name="operator")
    for confirm in ("1", '"true"', "1.0"):
        frame = '{"type": "torque_off", "id": "t", "confirm": ' + confirm + "}"
        ack = operator.send_raw(frame, message_id="t")
        operator.acks.pop("t", None)
        assert not ack.accepted and ack.code == "invalid_value", (confirm, ack)
    frame = operator.latest()
    assert all(j.torque_enabled for j in frame.joints)


# ---------------------------------------------------------------- connections and tokens


def test_connections_are_capped_per_address_and_in_total(server_factory: Factory) -> None:
    server = server_factory(max_connections_per_address=3, max_connections=5)
    open_sockets: list[ClientConnection] = []
    try:
        for _ in range(3):
            ws = _raw(server)
            ws.send(_hello(client="observer"))
            assert p.parse_server_message(ws.recv(timeout=10)).type == "welcome"
            open_sockets.append(ws)
        with pytest.raises((InvalidStatus, ConnectionClosed)):
            extra = _raw(server)
            open_sockets.append(extra)
            extra.send(_hello())
            extra.recv(timeout=10)
    finally:
        for ws in open_sockets:
            ws.close()
    deadline = time.monotonic() + 10
    while server.hub.clients and time.monotonic() < deadline:
        time.sleep(0.05)
    with _raw(server) as ws:  # freed slots are usable again
        ws.send(_hello())
        assert p.parse_server_message(ws.recv(timeout=10)).type == "welcome"


def test_observers_cannot_take_the_slots_the_operator_needs(server_factory: Factory) -> None:
    server = server_factory(max_observers=2)
    observers = [ScriptClient(server.ws_url, name=f"o{i}") for i in range(2)]
    for observer in observers:
        observer.connect()
    try:
        with pytest.raises(ConnectionError):
            ScriptClient(server.ws_url, name="o3").connect()
        operator = ScriptClient(server.ws_url, token=server.token, name="operator")
        operator.connect()
        assert operator.role == "controller"
        operator.close()
    finally:
        for observer in observers:
            observer.close()


def test_wrong_tokens_are_rate_limited_and_logged(server_factory: Factory,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    server = server_factory(bad_token_limit=4, bad_token_window_s=30.0)
    caplog.set_level(logging.WARNING)
    client = ScriptClient(server.ws_url, name="guesser", heartbeat_s=None)
    client.connect()
    codes = []
    with contextlib.suppress(ConnectionError, TimeoutError, ConnectionClosed):
        for i in range(20):  # one connection guessing
            ack = client.send(p.TakeControl(id=f"g{i}", token=f"guess-{i:04d}"), timeout_s=5)
            codes.append(ack.code)
    client.close()
    assert codes[:1] == ["bad_token"]
    assert len(codes) < 20, "20 guesses on one connection were all answered"
    # the address is now throttled: even a hello with a guess is refused as rate limited
    guesser = ScriptClient(server.ws_url, token="another-guess", name="again")
    with pytest.raises(ConnectionError, match="rate_limited"):
        guesser.connect()
    warnings = [r.getMessage() for r in caplog.records if "token" in r.getMessage()]
    assert any("wrong control token" in w and "127.0.0.1" in w for w in warnings), warnings
    assert all("guess-" not in w for w in warnings), "a guessed token was written to the log"


def test_a_newline_in_the_client_name_cannot_forge_a_log_line(
        shared_server: RunningServer, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    forged = "evil\n2026-01-01 WARNING app.server: robot stopped"
    with _raw(shared_server) as ws:
        ws.send(_hello(client=forged))
        assert p.parse_server_message(ws.recv(timeout=10)).type == "welcome"
    time.sleep(0.3)
    messages = [r.getMessage() for r in caplog.records]
    assert any("evil" in m for m in messages), messages
    assert all("\n" not in m for m in messages if "evil" in m)


# ---------------------------------------------------------------- REST bounds


def test_map_sizes_are_bounded(shared_server: RunningServer) -> None:
    limit = shared_server.settings.max_map_points
    for route in ("/api/terrain/map", "/api/terrain/jobs/x/map"):
        response = httpx.get(f"{shared_server.http_url}{route}?max_points={limit + 1}",
                             timeout=10)
        assert response.status_code == 422, (route, response.text)


def test_an_upload_is_bounded_while_it_streams(server_factory: Factory) -> None:
    server = server_factory(max_upload_bytes=1 << 20)
    port = int(server.http_url.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        head = (f"POST /api/terrain?filename=big.xyz HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                f"Authorization: Bearer {server.token}\r\nTransfer-Encoding: chunked\r\n\r\n")
        sock.sendall(head.encode())
        chunk = b"0.0 0.0 0.0\n" * 5000
        sent = 0
        reply = b""
        sock.settimeout(0.05)
        with contextlib.suppress(OSError):
            while sent < 200 << 20:  # the outsider would send 200 MB
                sock.sendall(f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n")
                sent += len(chunk)
                with contextlib.suppress(TimeoutError):
                    reply += sock.recv(4096)
                if reply:
                    break
        sock.settimeout(10)
        with contextlib.suppress(OSError):
            while b"\r\n\r\n" not in reply:
                data = sock.recv(4096)
                if not data:
                    break
                reply += data
    assert reply.startswith(b"HTTP/1.1 413"), reply[:200]
    assert sent < 20 << 20, f"the server read {sent} bytes before refusing"
    assert not list((server.recordings_dir / "uploads").glob("*"))


def _scan_bytes(seed: int) -> bytes:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.2, 0.2, size=(3000, 2))
    z = 0.01 * np.sin(20 * xy[:, 0]) + 0.002 * rng.standard_normal(3000)
    lines = [f"{x:.5f} {y:.5f} {zz:.5f}" for (x, y), zz in zip(xy, z, strict=True)]
    return ("\n".join(lines) + "\n").encode()


def test_scoring_jobs_queue_behind_a_bounded_pool_and_are_reaped(server_factory: Factory) -> None:
    server = server_factory(scoring_workers=1, max_queued_jobs=1)
    url = server.http_url + "/api/terrain"
    replies = [httpx.post(f"{url}?filename=s{i}.xyz", content=_scan_bytes(i),
                          headers=_auth(server), timeout=30) for i in range(3)]
    assert [r.status_code for r in replies] == [202, 202, 503], [r.text for r in replies]
    assert "busy" in replies[2].json()["detail"]
    assert replies[0].json()["state"] == "running" and replies[1].json()["state"] == "queued"
    bad = None
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        jobs = httpx.get(url + "/jobs", timeout=10).json()
        running = [j for j in jobs if j["state"] == "running"]
        assert len(running) <= 1, jobs
        if all(j["state"] in ("done", "failed") for j in jobs):
            if bad is None:  # then one that fails: its message names no server path
                bad = httpx.post(f"{url}?filename=bad.pcd", content=b"# not a pcd\n1 2\n",
                                 headers=_auth(server), timeout=30)
                assert bad.status_code == 202, bad.text
                continue
            break
        time.sleep(0.2)
    jobs = httpx.get(url + "/jobs", timeout=10).json()
    assert all(j["state"] in ("done", "failed") for j in jobs), jobs
    failed = next(j for j in jobs if j["name"] == "bad.pcd")
    assert failed["state"] == "failed" and "bad.pcd" in failed["message"]
    assert str(server.recordings_dir) not in failed["message"]
    assert "/" not in failed["message"], failed["message"]
    deadline = time.monotonic() + 10  # the monitor deletes the upload as the job ends
    while list((server.recordings_dir / "uploads").glob("*")) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not list((server.recordings_dir / "uploads").glob("*")), "uploads were kept"
    while multiprocessing.active_children() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [c for c in multiprocessing.active_children() if c.name.startswith("score-")]


# ---------------------------------------------------------------- the event loop


def test_set_foothold_is_computed_off_the_event_loop(server: RunningServer,
                                                     client_factory: Factory) -> None:
    threads: list[str] = []
    robot = server.robot
    original = robot.submit

    def recording_submit(command: Any) -> Any:
        threads.append(threading.current_thread().name)
        return original(command)

    robot.submit = recording_submit  # type: ignore[method-assign]
    try:
        operator = client_factory(server, token=server.token, name="operator")
        operator.wait_for(lambda t: all(x.grip == "gripped" for x in t.limbs), timeout_s=20)
        ack = operator.send(p.SetFoothold(id=operator.next_id(), limb="limb_0",
                                          point_world_m=(5.0, 5.0, 0.0),
                                          normal_world=(0.0, 0.0, 1.0)), timeout_s=10)
        assert ack.accepted is False  # out of reach: refused by the robot's own checks
        ack = operator.send(p.Stop(id=operator.next_id()))  # and the order is kept
        assert ack.accepted
    finally:
        robot.submit = original  # type: ignore[method-assign]
    assert threads and threads[0] != "MainThread" and not threads[0].startswith("uvicorn"), threads


# ---------------------------------------------------------------- under attack


ATTACKERS = Path(__file__).with_name("_attackers.py")


def test_a_healthy_controller_keeps_its_lease_under_every_attack(
        server_factory: Factory, host_pauses: Any) -> None:
    """Every flood of the issue at once (REST maps, invalid and deep frames, 16 MB frames,
    a crowd of connections, uploads), from a process of their own, for 15 s, while a scripted
    controller heartbeats at 10 Hz: it never loses its lease unless the whole machine paused."""
    timeout = 0.5  # the default: what the operator runs with
    server = server_factory(flat_wall=False, heartbeat_timeout_s=timeout, scoring_workers=1,
                            max_queued_jobs=1)
    operator = ScriptClient(server.ws_url, token=server.token, name="operator", heartbeat_s=0.1)
    operator.connect()
    losses: list[float] = []
    try:
        assert operator.role == "controller"
        holder = server.hub.lease.holder
        with host_pauses() as pauses:
            attack = subprocess.Popen([sys.executable, str(ATTACKERS), server.http_url,
                                       server.ws_url, server.token, "15"],
                                      stdout=subprocess.PIPE, text=True)
            assert attack.stdout is not None
            assert attack.stdout.readline().strip() == "started"
            t0 = time.monotonic()
            while attack.poll() is None:
                if server.hub.lease.holder != holder:
                    losses.append(time.monotonic())
                    break
                time.sleep(0.01)
            out, _ = attack.communicate(timeout=120)
        counts = json.loads(out.strip().splitlines()[-1])
        print(f"attacks answered in 15 s: {counts}; lease losses: {len(losses)}")
        status = httpx.get(server.http_url + "/api/status", timeout=30).json()
    finally:
        operator.close()
    # only the machine excuses a lost lease: a pause of the whole VM, or a run queue so long that
    # a process of its own that only sleeps (the probe) waited over 0.15 s of the last 0.7 s to
    # run (seen at a load average of 18 on 2 cores; today's code lost it with none at all)
    for lost in losses:
        paused = pauses.within(lost - timeout - 0.2, lost)
        assert paused > timeout - 0.35, f"lease lost at {lost - t0:.2f} s, host paused {paused} s"
    assert status["robot_running"] is True
    # the attacks ran (and were answered: a server that chokes on them answers few)
    assert counts["rest"] > 10 and counts["frames"] > 100 and counts["connections"] > 5, counts


# ---------------------------------------------------------------- the console


@pytest.fixture
def console(server: RunningServer) -> Iterator[Any]:
    from app.console._cli_console import ConsoleSession  # noqa: PLC0415 - viser is heavy
    from app.console._demo import free_port  # noqa: PLC0415

    session = ConsoleSession(server.ws_url, server.token, free_port(), timeout_s=60)
    try:
        deadline = time.monotonic() + 30
        while session.link.role != "controller" and time.monotonic() < deadline:
            time.sleep(0.05)
        assert session.link.role == "controller"
        yield session
    finally:
        session.close()


def _viser_socket(console: Any, **kwargs: Any) -> ClientConnection:
    """A hand-made viser tab: the handshake a browser makes, then the camera message after
    which viser counts a tab as connected."""
    import msgspec  # noqa: PLC0415
    import viser  # noqa: PLC0415

    ws = connect(console.plain_url.replace("http://", "ws://"), open_timeout=10,
                 subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
                 max_size=2**26, **kwargs)
    ws.send(msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 2.0],
        "fov": 1.0, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
        "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 0.0, 1.0]}))
    return ws


def _click(ws: ClientConnection, handle: Any) -> None:
    import msgspec  # noqa: PLC0415

    ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid,
                                    "updates": {"value": True}}))


def _drain(ws: ClientConnection, seconds: float) -> bytes:
    received = b""
    deadline = time.monotonic() + seconds
    with contextlib.suppress(TimeoutError, ConnectionClosed):
        while time.monotonic() < deadline:
            frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
            received += frame if isinstance(frame, bytes) else frame.encode()
    return received


def test_the_console_refuses_a_foreign_origin_and_host(console: Any) -> None:
    with pytest.raises(InvalidStatus) as refused:
        _viser_socket(console, origin=EVIL).close()
    assert _status(refused.value) == 403
    port = int(console.plain_url.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(f"GET / HTTP/1.1\r\nHost: evil.example:{port}\r\n\r\n".encode())
        assert b" 403 " in sock.recv(4096).split(b"\r\n", 1)[0]
    with _viser_socket(console, origin=console.plain_url) as ws:  # its own page is welcome
        assert _drain(ws, 0.5)


def test_nothing_is_commanded_through_the_console_before_login(server: RunningServer,
                                                               console: Any) -> None:
    stop_button = console.app.teleop.stop
    stops: list[str] = []  # every stop the console sent to the server (its acks come back)
    console.link.listeners.ack.append(
        lambda ack, kind: stops.append(str(ack.id)) if kind == "stop" else None)
    with _viser_socket(console) as ws:  # a tab that did not log in
        sent = _drain(ws, 1.0)
        _click(ws, stop_button)
        _drain(ws, 1.5)
    assert stops == [], "an anonymous tab pressed STOP"
    assert console.auth.dropped >= 1
    assert server.token.encode() not in sent, "the console sent the token to a browser"
    page = httpx.get(console.plain_url, timeout=10)
    assert server.token not in page.text

    login = console.url
    reply = httpx.get(login, timeout=10, follow_redirects=False)
    assert reply.status_code == 303 and reply.headers["location"] == "/"
    cookie = reply.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and server.token not in cookie
    assert httpx.get(login, timeout=10, follow_redirects=False).status_code == 403  # once only
    with _viser_socket(console, additional_headers={"Cookie": cookie.split(";")[0]}) as ws:
        sent = _drain(ws, 1.0)
        _click(ws, stop_button)
        deadline = time.monotonic() + 10
        while not stops and time.monotonic() < deadline:
            time.sleep(0.05)
    assert len(stops) == 1, "the logged-in tab could not press STOP"
    assert server.token.encode() not in sent


def test_the_console_login_form_checks_the_token_and_throttles_guesses(console: Any) -> None:
    auth = console.auth
    assert auth.login(9001, "not-the-token") == (False, "wrong token")
    assert not auth.allows(9001)
    for _ in range(10):
        ok, message = auth.login(9002, "guess")
    assert not ok and "too many" in message
    ok, _ = auth.login(9003, console.link.token)
    assert not ok, "a right token was compared while guesses are throttled"
