"""A scripted protocol client (blocking, thread-based) for scripts, tests and benchmarks.

It speaks ``app.protocol`` over ``/ws`` exactly as the console does: hello first, a heartbeat
thread that keeps the lease, one :class:`~app.protocol.Ack` awaited per command.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable

from pydantic import ValidationError
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from app import protocol

__all__ = ["HelloRefusedError", "ScriptClient"]

logger = logging.getLogger(__name__)


class HelloRefusedError(ConnectionError):
    """The server refused the hello; ``refusal`` says why."""

    def __init__(self, refusal: protocol.HelloRefused) -> None:
        super().__init__(f"{refusal.code}: {refusal.message}")
        self.refusal = refusal


class ScriptClient:
    """One connection to a robot server.

    Parameters
    ----------
    url : ``ws://127.0.0.1:PORT/ws``.
    token : control token; with it (and without ``observe``) the client takes the free lease.
    heartbeat_s : heartbeat period [s] while controlling; ``None`` sends none.
    """

    def __init__(self, url: str, *, token: str | None = None, observe: bool = False,
                 name: str = "script", heartbeat_s: float | None = 0.1) -> None:
        self.url = url
        self.token = token
        self.observe = observe
        self.name = name
        self.heartbeat_s = heartbeat_s
        self.welcome: protocol.Welcome | None = None
        self.leases: list[protocol.LeaseState] = []
        self.acks: dict[str, protocol.Ack] = {}
        self.anonymous_acks: deque[protocol.Ack] = deque()
        self.previews: dict[str, protocol.FootholdPreview] = {}
        self.plans: dict[str, protocol.FootholdSuggestions | protocol.ClimbPlan] = {}
        """Planner answers (suggestions, plans) by request id."""
        self.telemetry: deque[protocol.Telemetry] = deque(maxlen=5000)
        self.truth: deque[protocol.SimTruth] = deque(maxlen=1000)
        """The simulated world's truth frames (simulation only), newest last."""
        self.telemetry_received = 0
        self.ack_times: dict[str, float] = {}
        self._ws: ClientConnection | None = None
        self._ids = itertools.count(1)
        self._cond = threading.Condition()
        self._heartbeat_stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.closed = False
        self._last_sent_s = 0.0

    # ------------------------------------------------------------------ connection

    def connect(self, *, version: int = protocol.PROTOCOL_VERSION,
                timeout_s: float = 10.0) -> protocol.Welcome:
        """Open the socket and say hello; raise :class:`HelloRefusedError` if refused."""
        self._ws = connect(self.url, open_timeout=timeout_s, max_size=2**24)
        hello = protocol.Hello(version=version, token=self.token, observe=self.observe,
                               client=self.name)
        self._ws.send(protocol.encode(hello))
        reply = protocol.parse_server_message(self._ws.recv(timeout=timeout_s))
        if isinstance(reply, protocol.HelloRefused):
            self._ws.close()
            self.closed = True
            raise HelloRefusedError(reply)
        if not isinstance(reply, protocol.Welcome):
            raise ConnectionError(f"expected welcome, got {reply.type}")
        self.welcome = reply
        receiver = threading.Thread(target=self._receive, name=f"{self.name}-rx", daemon=True)
        receiver.start()
        self._threads.append(receiver)
        if self.heartbeat_s is not None:
            beat = threading.Thread(target=self._beat, name=f"{self.name}-hb", daemon=True)
            beat.start()
            self._threads.append(beat)
        return reply

    def close(self) -> None:
        """Stop the heartbeat and close the socket."""
        self._heartbeat_stop.set()
        if self._ws is not None:
            self._ws.close()
        for thread in self._threads:
            thread.join(timeout=5.0)
        self.closed = True

    def stop_heartbeat(self) -> float:
        """Stop sending heartbeats (simulate a lost link); return when the last one went [s]."""
        self._heartbeat_stop.set()
        for thread in self._threads[1:]:
            thread.join(timeout=5.0)
        return self._last_sent_s

    @property
    def role(self) -> protocol.Role:
        """The role the server gave us last."""
        if self.leases:
            return self.leases[-1].role
        return self.welcome.role if self.welcome else "observer"

    # ------------------------------------------------------------------ commands

    def next_id(self) -> str:
        """A fresh command id."""
        return f"{self.name}-{next(self._ids)}"

    def send(self, command: protocol.Command, *, timeout_s: float = 5.0) -> protocol.Ack:
        """Send a command and wait for its acknowledgement."""
        self._send_text(protocol.encode(command))
        return self.wait_ack(command.id, timeout_s=timeout_s)

    def send_nowait(self, command: protocol.Command) -> None:
        """Send a command without waiting (collect its ack later with :meth:`wait_ack`)."""
        self._send_text(protocol.encode(command))

    def send_raw(self, text: str | bytes, *, message_id: str | None = None,
                 timeout_s: float = 5.0) -> protocol.Ack:
        """Send any frame; wait for the ack with ``message_id`` (or the next one without id)."""
        self._send_text(text)
        if message_id is not None:
            return self.wait_ack(message_id, timeout_s=timeout_s)
        with self._cond:
            if not self._cond.wait_for(lambda: bool(self.anonymous_acks) or self.closed,
                                       timeout_s):
                raise TimeoutError("no acknowledgement for a frame without id")
            if not self.anonymous_acks:
                raise ConnectionError("connection closed")
            return self.anonymous_acks.popleft()

    def wait_ack(self, message_id: str, *, timeout_s: float = 5.0) -> protocol.Ack:
        """The acknowledgement of ``message_id`` (waits for it)."""
        with self._cond:
            if not self._cond.wait_for(lambda: message_id in self.acks or self.closed, timeout_s):
                raise TimeoutError(f"no acknowledgement for {message_id} in {timeout_s} s")
            if message_id not in self.acks:
                raise ConnectionError(f"connection closed before the ack of {message_id}")
            return self.acks[message_id]

    def preview(self, request: protocol.PreviewFoothold, *,
                timeout_s: float = 5.0) -> protocol.FootholdPreview:
        """Send a preview request; return the preview (``ValueError`` if refused)."""
        ack = self.send(request, timeout_s=timeout_s)
        if not ack.accepted:
            raise ValueError(f"preview refused: {ack.code}: {ack.message}")
        return self.wait_preview(request.id, timeout_s=timeout_s)

    def wait_plan(self, message_id: str, *, timeout_s: float = 30.0
                  ) -> protocol.FootholdSuggestions | protocol.ClimbPlan:
        """The planner's answer to request ``message_id`` (after its ack)."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while message_id not in self.plans:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.closed:
                    raise TimeoutError(f"no planner answer to {message_id} in {timeout_s} s")
                self._cond.wait(remaining)
            return self.plans[message_id]

    def wait_preview(self, message_id: str, *, timeout_s: float = 5.0) -> protocol.FootholdPreview:
        """The preview answering request ``message_id`` (waits for it)."""
        with self._cond:
            if not self._cond.wait_for(lambda: message_id in self.previews, timeout_s):
                raise TimeoutError(f"no preview for {message_id}")
            return self.previews[message_id]

    # ------------------------------------------------------------------ telemetry

    def latest(self, *, timeout_s: float = 5.0) -> protocol.Telemetry:
        """A telemetry frame received after this call."""
        with self._cond:
            seen = self.telemetry_received
            if not self._cond.wait_for(lambda: self.telemetry_received > seen, timeout_s):
                raise TimeoutError(f"no telemetry for {timeout_s} s")
            return self.telemetry[-1]

    def wait_for(self, predicate: Callable[[protocol.Telemetry], bool], *,
                 timeout_s: float = 10.0) -> protocol.Telemetry:
        """The first new telemetry frame for which ``predicate`` holds."""
        deadline = time.monotonic() + timeout_s
        last: protocol.Telemetry | None = None
        while time.monotonic() < deadline:
            try:
                last = self.latest(timeout_s=max(0.01, deadline - time.monotonic()))
            except TimeoutError:
                break
            if predicate(last):
                return last
        raise TimeoutError(f"telemetry condition not met in {timeout_s} s (last: {last})")

    # ------------------------------------------------------------------ threads

    def _send_text(self, text: str | bytes) -> None:
        if self._ws is None:
            raise ConnectionError("not connected")
        self._ws.send(text)
        self._last_sent_s = time.monotonic()

    def _beat(self) -> None:
        assert self.heartbeat_s is not None
        while not self._heartbeat_stop.wait(self.heartbeat_s):
            if self.role != "controller":
                continue
            try:
                self._send_text(protocol.encode(protocol.Heartbeat(id=self.next_id())))
            except ConnectionClosed:
                return

    def _receive(self) -> None:
        assert self._ws is not None
        try:
            for frame in self._ws:
                try:
                    message = protocol.parse_server_message(frame)
                except ValidationError:
                    logger.error("server sent an invalid frame: %.200s", frame)
                    continue
                now = time.monotonic()
                with self._cond:
                    if isinstance(message, protocol.Telemetry):
                        self.telemetry.append(message)
                        self.telemetry_received += 1
                    elif isinstance(message, protocol.Ack):
                        if message.id is None:
                            self.anonymous_acks.append(message)
                        else:
                            self.acks[message.id] = message
                            self.ack_times[message.id] = now
                    elif isinstance(message, protocol.FootholdPreview):
                        self.previews[message.id] = message
                    elif isinstance(message, protocol.FootholdSuggestions | protocol.ClimbPlan):
                        self.plans[message.id] = message
                    elif isinstance(message, protocol.LeaseState):
                        self.leases.append(message)
                    elif isinstance(message, protocol.SimTruth):  # world (#11): sim truth
                        self.truth.append(message)
                    self._cond.notify_all()
        except ConnectionClosed:
            pass
        finally:
            with self._cond:
                self.closed = True
                self._cond.notify_all()
