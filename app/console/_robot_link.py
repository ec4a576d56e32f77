"""The console's WebSocket client: one asyncio loop in its own thread, speaking app/protocol.py.

viser callbacks run in viser's thread pool and must never block; they call :meth:`RobotLink.send`,
which hands the message to this loop with ``asyncio.run_coroutine_threadsafe`` and returns the
command id at once.

The loop thread does only socket I/O: it receives frames, sends commands and the heartbeat.
Everything the server says is parsed and handed to the listener callbacks on a second thread
(``robot-link-dispatch``), so no work of the UI (parsing 50 telemetry frames a second,
drawing, a slow listener) can delay a heartbeat: a UI that falls behind drops stale telemetry
frames (never acks, previews or lease changes), and the server keeps seeing the operator. The
dispatch thread runs at a lower scheduling priority than the loop thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pydantic
import websockets
from websockets.asyncio.client import ClientConnection, connect

from app import protocol

logger = logging.getLogger(__name__)

HEARTBEAT_PERIOD_S = 0.05
"""Four times inside the server's 0.2 s requirement: a loaded machine stalls threads."""
RECONNECT_PERIOD_S = 1.0
UI_NICENESS = 5
"""How much lower the UI's threads are scheduled than the link's I/O thread (``nice``)."""
_TELEMETRY_PREFIX = '{"type":"telemetry"'


def lower_thread_priority(niceness: int = UI_NICENESS) -> None:
    """Schedule the calling thread ``niceness`` steps lower (Linux: per-thread nice), so the
    link's heartbeat thread wins the CPU on a busy machine; a no-op where not supported."""
    with contextlib.suppress(AttributeError, OSError):
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + niceness)


@dataclass
class LinkListeners:
    """Callbacks for what the server sends; each runs on the link's dispatch thread."""

    telemetry: list[Callable[[protocol.Telemetry], None]] = field(default_factory=list)
    ack: list[Callable[[protocol.Ack, str | None], None]] = field(default_factory=list)
    preview: list[Callable[[protocol.FootholdPreview], None]] = field(default_factory=list)
    lease: list[Callable[[protocol.LeaseState], None]] = field(default_factory=list)
    status: list[Callable[[str], None]] = field(default_factory=list)
    suggestions: list[Callable[[protocol.FootholdSuggestions], None]] = field(
        default_factory=list)
    """The planner's foothold suggestions (answers to ``suggest_footholds``)."""
    plan: list[Callable[[protocol.ClimbPlan], None]] = field(default_factory=list)
    """The planner's plans (answers to ``plan_climb``)."""
    truth: list[Callable[[protocol.SimTruth], None]] = field(default_factory=list)
    """The simulated world's truth (simulation only: a real robot never sends it)."""


def http_base_of(ws_url: str) -> str:
    """``ws://host:port/ws`` → ``http://host:port`` (wss → https) for the REST routes."""
    if ws_url.startswith("ws://"):
        rest, scheme = ws_url[5:], "http://"
    elif ws_url.startswith("wss://"):
        rest, scheme = ws_url[6:], "https://"
    else:
        raise ValueError(f"robot URL must start with ws:// or wss://, got {ws_url!r}")
    host = rest.split("/", 1)[0]
    if not host:
        raise ValueError(f"robot URL has no host: {ws_url!r}")
    return scheme + host


class RobotLink:
    """Connects, says hello (with the token, to control), keeps the lease with heartbeats,
    reconnects after a drop (never replaying old commands) and dispatches server messages."""

    def __init__(self, url: str, token: str | None, *, client_name: str = "limbero-console"):
        http_base_of(url)  # validates the scheme early, with a clear message
        self.url = url
        self.token = token
        self.client_name = client_name
        self.listeners = LinkListeners()
        self.role: protocol.Role = "observer"
        self.connected = threading.Event()
        self.welcome: protocol.Welcome | None = None
        self._ids = itertools.count(1)
        self._pending: dict[str, str] = {}
        self._pending_lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="robot-link", daemon=True)
        self._ws: ClientConnection | None = None
        self._stopping = False
        self._last_beat = 0.0
        self._last_gap_log = 0.0
        self.max_heartbeat_gap_s = 0.0
        """Longest gap between two heartbeats while controlling [s] (for tests and bench)."""
        self.dropped_telemetry = 0
        """Stale telemetry frames the dispatch thread skipped because newer ones waited."""
        self._inbox: queue.SimpleQueue[str | bytes | None] = queue.SimpleQueue()
        self._dispatcher = threading.Thread(target=self._dispatch_loop,
                                            name="robot-link-dispatch", daemon=True)

    # ------------------------------------------------------------------ any thread
    def start(self) -> None:
        """Start the link threads; returns at once (``connected`` tells when it is up)."""
        self._dispatcher.start()
        self._thread.start()

    def stop(self) -> None:
        """Close the socket and end the thread (the server then stops the robot if we held
        control: lost operator link means stop)."""
        self._stopping = True
        if self._loop.is_running():
            self._loop.call_soon_threadsafe(self._cancel_all)
        self._thread.join(timeout=3.0)
        self._inbox.put(None)
        if self._dispatcher.is_alive():
            self._dispatcher.join(timeout=3.0)

    def next_id(self) -> str:
        """A fresh command id (``c1``, ``c2``, ...)."""
        return f"c{next(self._ids)}"

    def send(self, command: Any) -> str:
        """Queue a protocol command (pydantic model with an ``id``); returns its id. Never
        blocks. If not connected the command is dropped and an ``Ack`` refusal is dispatched,
        so the operator hears about it like any other refusal."""
        message_id = str(command.id)
        kind = str(command.type)
        with self._pending_lock:
            self._pending[message_id] = kind
        if not self.connected.is_set() or not self._loop.is_running():
            self._dispatch_ack(protocol.Ack(
                id=message_id, command=kind, accepted=False, code="not_connected",
                message="not connected to the robot server; nothing was sent",
            ))
            return message_id
        asyncio.run_coroutine_threadsafe(self._send_text(protocol.encode(command)), self._loop)
        return message_id

    # ------------------------------------------------------------------ loop thread
    def _cancel_all(self) -> None:
        for task in asyncio.all_tasks(self._loop):
            task.cancel()

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._main())
        except (asyncio.CancelledError, RuntimeError):
            pass
        finally:
            self._loop.close()

    async def _send_text(self, text: str) -> None:
        ws = self._ws
        if ws is None:
            return
        try:
            await ws.send(text)
        except websockets.ConnectionClosed:
            logger.info("send on a closed connection dropped")

    def _status(self, text: str) -> None:
        for callback in self.listeners.status:
            callback(text)

    async def _main(self) -> None:
        while not self._stopping:
            try:
                await self._session()
            except (OSError, websockets.WebSocketException, asyncio.TimeoutError) as exc:
                logger.info("robot link: %s", exc)
                self._status(f"disconnected ({exc}); retrying")
            self.connected.clear()
            self._ws = None
            if self._stopping:
                break
            await asyncio.sleep(RECONNECT_PERIOD_S)

    async def _session(self) -> None:
        async with connect(self.url, open_timeout=3.0, max_size=2**24) as ws:
            self._ws = ws
            await ws.send(protocol.encode(protocol.Hello(
                version=protocol.PROTOCOL_VERSION, token=self.token, client=self.client_name
            )))
            first = protocol.parse_server_message(await asyncio.wait_for(ws.recv(), 5.0))
            if isinstance(first, protocol.HelloRefused):
                self._status(f"refused by the server: {first.message}")
                self._stopping = first.code in {"wrong_version", "bad_token"}
                return
            if not isinstance(first, protocol.Welcome):
                raise websockets.InvalidMessage(f"expected welcome, got {first.type}")
            self.welcome = first
            self.role = first.role
            self.connected.set()
            self._status(f"connected as {first.role}")
            heartbeat = asyncio.create_task(self._heartbeat(ws))
            try:
                async for raw in ws:
                    self._inbox.put(raw)  # parsed and dispatched on the dispatch thread
                    # Buffered frames may not yield to the loop: beat from here too.
                    await self._beat_if_due(ws)
            finally:
                heartbeat.cancel()

    async def _beat_if_due(self, ws: ClientConnection) -> None:
        now = time.monotonic()
        if self.role == "controller" and now - self._last_beat >= HEARTBEAT_PERIOD_S:
            gap = now - self._last_beat if self._last_beat else 0.0
            self.max_heartbeat_gap_s = max(self.max_heartbeat_gap_s, gap)
            if gap > 0.3 and now - self._last_gap_log > 10.0:  # at most one line per 10 s
                self._last_gap_log = now
                logger.warning("heartbeat gap %.2f s (the server stops the robot at %.1f s)",
                               gap, protocol.HEARTBEAT_TIMEOUT_S)
            self._last_beat = now
            await ws.send(protocol.encode(protocol.Heartbeat(id=f"hb{next(self._ids)}")))

    async def _heartbeat(self, ws: ClientConnection) -> None:
        while True:
            await self._beat_if_due(ws)
            await asyncio.sleep(HEARTBEAT_PERIOD_S / 2)

    # ------------------------------------------------------------------ dispatch thread
    def _dispatch_loop(self) -> None:
        """Parse and dispatch what the loop received, in order; of the telemetry frames
        waiting at once only the newest is handled (the UI fell behind: the older ones are
        stale). Acks, previews and lease changes are never skipped."""
        lower_thread_priority()
        while True:
            batch = [self._inbox.get()]
            while not self._inbox.empty():
                batch.append(self._inbox.get_nowait())
            newest = max((i for i, item in enumerate(batch)
                          if item is not None and self._is_telemetry(item)), default=-1)
            for i, item in enumerate(batch):
                if item is None:
                    return
                if i != newest and self._is_telemetry(item):
                    self.dropped_telemetry += 1
                    continue
                self._handle(item)

    @staticmethod
    def _is_telemetry(raw: str | bytes) -> bool:
        head = raw[:len(_TELEMETRY_PREFIX)]
        return (head.decode(errors="replace") if isinstance(head, bytes) else head) \
            == _TELEMETRY_PREFIX

    def _handle(self, raw: str | bytes) -> None:
        try:
            message = protocol.parse_server_message(raw)
        except pydantic.ValidationError as exc:
            logger.warning("unreadable server message dropped: %s", exc)
            return
        try:
            if isinstance(message, protocol.Telemetry):
                for cb_t in self.listeners.telemetry:
                    cb_t(message)
            elif isinstance(message, protocol.Ack):
                if message.id is not None and message.id.startswith("hb") and message.accepted:
                    return
                self._dispatch_ack(message)
            elif isinstance(message, protocol.FootholdPreview):
                for cb_p in self.listeners.preview:
                    cb_p(message)
            elif isinstance(message, protocol.LeaseState):
                self.role = message.role
                for cb_l in self.listeners.lease:
                    cb_l(message)
            elif isinstance(message, protocol.FootholdSuggestions):
                for cb_s in self.listeners.suggestions:
                    cb_s(message)
            elif isinstance(message, protocol.ClimbPlan):
                for cb_c in self.listeners.plan:
                    cb_c(message)
            elif isinstance(message, protocol.SimTruth):
                for cb_w in self.listeners.truth:
                    cb_w(message)
        except Exception:  # a listener bug must not kill the link (and so stop the robot)
            logger.exception("listener failed on %s", message.type)

    def _dispatch_ack(self, ack: protocol.Ack) -> None:
        with self._pending_lock:
            kind = self._pending.pop(ack.id, None) if ack.id else None
        for callback in self.listeners.ack:
            callback(ack, kind or ack.command)
