"""The server's gate: Host and Origin, connection caps, REST concurrency, token guessing, and
the two text helpers that keep secrets out of files and forged lines out of logs.

Everything a request can cost is bounded here before the app does any work for it:

- ``Host`` must be one of the server's own (a DNS-rebinding page sends its own name);
- a browser's ``Origin`` must be the console's or the server's own page on ``/ws`` and on any
  request that changes the server (a page in the operator's browser must not command the robot);
- ``/ws`` connections are capped per address and in total (refused with 403 before the
  handshake), REST requests in flight are capped (503 at once), so neither can starve the event
  loop that serves the controller's heartbeats;
- wrong tokens are counted per address: past the limit in the window the address is refused
  ``rate_limited`` whatever it sends, and every wrong token is logged (never its text).
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from collections import Counter, deque
from typing import Any

from starlette.responses import PlainTextResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from app.server._settings import ServerSettings

__all__ = ["REDACTED", "GuardMiddleware", "TokenGuard", "printable", "redact"]

logger = logging.getLogger(__name__)

REDACTED = "<redacted>"
_TOKEN_FIELD = re.compile(r"""(["']token["']\s*:\s*)(["'])(?:\\.|(?!\2).)*(\2?)""", re.DOTALL)
_SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def printable(text: str, limit: int = 64) -> str:
    """``text`` safe for one log line: control characters and non-ASCII escaped, cut to
    ``limit`` characters (a client name with a newline cannot forge a line)."""
    escaped = text[:limit].encode("unicode_escape").decode("ascii")
    return escaped + ("…" if len(text) > limit else "")


def _redact_value(data: Any, depth: int = 0) -> Any:
    if depth > 32:
        return REDACTED
    if isinstance(data, dict):
        return {k: REDACTED if k == "token" else _redact_value(v, depth + 1)
                for k, v in data.items()}
    if isinstance(data, list):
        return [_redact_value(v, depth + 1) for v in data]
    return data


def redact(text: str, token: str) -> str:
    """``text`` (a client frame, valid or not) with every token in it replaced: the value of
    any ``token`` field (parsed, or by pattern when the frame is not JSON) and the control
    token itself wherever it appears."""
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        data = None
    if isinstance(data, dict | list):
        text = json.dumps(_redact_value(data), separators=(",", ":"))
    text = _TOKEN_FIELD.sub(lambda m: f"{m.group(1)}{m.group(2)}{REDACTED}{m.group(3)}", text)
    return text.replace(token, REDACTED) if token else text


class TokenGuard:
    """Wrong tokens per address in a sliding window (thread-safe: REST runs in threads).

    Parameters
    ----------
    limit : wrong tokens an address may try per ``window_s`` before it is refused.
    window_s : the window [s].
    """

    def __init__(self, limit: int, window_s: float) -> None:
        self.limit = limit
        self.window_s = window_s
        self._failures: dict[str, deque[float]] = {}
        self._lock = threading.Lock()
        self.refused = 0

    def _recent(self, address: str, now: float) -> deque[float]:
        times = self._failures.setdefault(address, deque())
        while times and now - times[0] > self.window_s:
            times.popleft()
        return times

    def throttled(self, address: str) -> bool:
        """Whether ``address`` has used up its wrong tokens (then no token is even compared)."""
        with self._lock:
            blocked = len(self._recent(address, time.monotonic())) >= self.limit
            if blocked:
                self.refused += 1
                if self.refused == 1 or self.refused % 100 == 0:
                    logger.warning("token attempts from %s refused: over %d wrong tokens in "
                                   "%.0f s (%d refused so far)", printable(address),
                                   self.limit, self.window_s, self.refused)
            return blocked

    def failed(self, address: str, where: str) -> None:
        """Count and log one wrong token from ``address`` (``where`` says on what)."""
        with self._lock:
            times = self._recent(address, time.monotonic())
            times.append(time.monotonic())
            if len(self._failures) > 4096:  # bounded: forget the oldest addresses
                self._failures.pop(next(iter(self._failures)))
            count = len(times)
        logger.warning("wrong control token from %s on %s (%d in %.0f s)", printable(address),
                       where, count, self.window_s)


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return bytes(value).decode("latin-1")
    return None


class GuardMiddleware:
    """Pure ASGI middleware in front of every route (see the module docstring)."""

    def __init__(self, app: ASGIApp, settings: ServerSettings) -> None:
        self.app = app
        self.hosts = settings.own_hosts()
        self.origins = settings.own_origins()
        self.max_connections = settings.max_connections
        self.max_per_address = settings.max_connections_per_address
        self.max_http = settings.max_http_requests
        self.sockets: Counter[str] = Counter()
        self.http_in_flight = 0
        self.refused: Counter[str] = Counter()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        why = self._refusal(scope)
        if why is not None:
            self.refused[why] += 1
            await self._refuse(scope, receive, send, why)
            return
        if scope["type"] == "websocket":
            address = (scope.get("client") or ("?", 0))[0]
            total = sum(self.sockets.values())
            if total >= self.max_connections or self.sockets[address] >= self.max_per_address:
                self.refused["connections"] += 1
                if self.refused["connections"] % 100 == 1:
                    logger.warning("connection from %s refused: %d open (%d from it)",
                                   printable(address), total, self.sockets[address])
                await self._refuse(scope, receive, send, "too many connections")
                return
            self.sockets[address] += 1
            try:
                await self.app(scope, receive, send)
            finally:
                self.sockets[address] -= 1
                if self.sockets[address] <= 0:
                    del self.sockets[address]
            return
        if self.http_in_flight >= self.max_http:
            self.refused["busy"] += 1
            response = PlainTextResponse("busy: too many requests at once; retry", 503,
                                         headers={"Retry-After": "1"})
            await response(scope, receive, send)
            return
        self.http_in_flight += 1
        try:
            await self.app(scope, receive, send)
        finally:
            self.http_in_flight -= 1

    def _refusal(self, scope: Scope) -> str | None:
        host = _header(scope, b"host")
        hosts = sum(1 for key, _ in scope.get("headers", ()) if key == b"host")
        if host is None or hosts != 1 or host.lower() not in self.hosts:
            return "unknown Host"
        origin = _header(scope, b"origin")
        if origin is None:
            return None  # not a browser: no page can borrow the operator's session
        needs_origin = scope["type"] == "websocket" or scope.get("method") not in _SAFE_METHODS
        if needs_origin and origin.rstrip("/").lower() not in self.origins:
            return "foreign Origin"
        return None

    async def _refuse(self, scope: Scope, receive: Receive, send: Send, why: str) -> None:
        if why != "too many connections":
            logger.warning("%s %s refused: %s (Host %s, Origin %s)", scope["type"],
                           printable(str(scope.get("path", ""))), why,
                           printable(_header(scope, b"host") or "-"),
                           printable(_header(scope, b"origin") or "-"))
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})  # before accept: HTTP 403
            return
        status = 400 if why == "unknown Host" else 403
        await PlainTextResponse(f"refused: {why}", status)(scope, receive, send)
