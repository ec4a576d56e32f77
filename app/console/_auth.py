"""Who may command the robot through this console: the operator who showed the token.

The console holds the control token server-side (from ``--token``, or from the operator's login
when started without one) and never sends it to a browser. A browser tab commands nothing until
it logs in, in one of two ways:

- a **one-time login link** (``/login/<code>``, what ``limbero demo`` and ``limbero console``
  print): opening it sets an ``HttpOnly``, ``SameSite=Strict`` session cookie and redirects to
  the console; the code works once and for :data:`LINK_LIFETIME_S`;
- the **login form** the tab shows: the operator types the token; it is compared in constant
  time (or, without ``--token``, checked with the robot server's hello), and wrong tokens are
  rate-limited (:data:`MAX_FAILURES` per :data:`FAILURE_WINDOW_S`) and logged.

Until then every message the tab sends to the shared GUI and scene (buttons, clicks, sliders) is
dropped before viser dispatches it; only the tab's own login form answers. The console's
WebSocket handshake is checked too: ``Host`` must be the console's own address (a DNS-rebinding
page sends its own name) and a browser's ``Origin`` the console's own page (a page elsewhere in
the operator's browser must not command the robot).

viser exposes no hook for its handshake, so :func:`guarded_viser` wraps the ``process_request``
viser gives websockets' ``serve`` while the viser server starts, and the message gate wraps its
server-level dispatch (``WebsockServer._handle_incoming_message``); both are viser internals,
checked by ``tests/app/server/test_attacks.py``, and fail closed if viser changes them.
"""

from __future__ import annotations

import contextlib
import hmac
import http
import io
import logging
import secrets
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from http.cookies import SimpleCookie
from typing import Any

import viser
import websockets.asyncio.server
from websockets.http11 import Request, Response

from app import protocol

logger = logging.getLogger(__name__)

LINK_LIFETIME_S = 600.0
"""A one-time login link expires this long after it was made [s]."""
MAX_FAILURES = 5
FAILURE_WINDOW_S = 60.0
"""At most :data:`MAX_FAILURES` wrong tokens per this window [s]; then logins wait."""
_MAX_CODES = 64
_MAX_SESSIONS = 256


def _printable(text: str, limit: int = 64) -> str:
    return text[:limit].encode("unicode_escape").decode("ascii")


def check_token_with_server(robot_url: str, token: str, *, timeout_s: float = 5.0) -> bool:
    """Whether the robot server at ``robot_url`` accepts ``token`` (a hello that only watches,
    closed at once): how a console started without ``--token`` checks an operator's login."""
    from websockets.sync.client import connect  # noqa: PLC0415 - only for this check

    try:
        with connect(robot_url, open_timeout=timeout_s, max_size=2**20) as ws:
            ws.send(protocol.encode(protocol.Hello(version=protocol.PROTOCOL_VERSION,
                                                   token=token, observe=True,
                                                   client="console-login")))
            reply = protocol.parse_server_message(ws.recv(timeout=timeout_s))
    except (OSError, TimeoutError, websockets.WebSocketException, ValueError) as exc:
        logger.warning("could not check the token with the robot server: %s", exc)
        return False
    return isinstance(reply, protocol.Welcome)


class ConsoleAuth:
    """The console's logins: one-time codes, session cookies, the tabs that logged in.

    Parameters
    ----------
    token : the control token the console was started with, or ``None`` (then a login is
        checked with ``check_token`` and the token it proves becomes the console's).
    check_token : how a typed token is checked when the console has none (the server's hello).
    on_token : called with the token a login proved, when the console had none.
    """

    def __init__(self, token: str | None, *, check_token: Callable[[str], bool] | None = None,
                 on_token: Callable[[str], None] | None = None) -> None:
        self._token = token
        self._check_token = check_token
        self._on_token = on_token
        self._codes: dict[str, float] = {}
        self._sessions: set[str] = set()
        self._clients: set[int] = set()
        self._failures: deque[float] = deque()
        self._lock = threading.Lock()
        self._viser: viser.ViserServer | None = None
        self.cookie_name = f"limbero_console_{secrets.token_hex(4)}"
        self.dropped = 0
        """Messages of tabs that had not logged in, dropped before viser dispatched them."""

    @property
    def has_token(self) -> bool:
        """Whether the console holds a control token (it can command the robot at all)."""
        return self._token is not None

    # ------------------------------------------------------------------ login links
    def new_login_path(self) -> str:
        """A fresh one-time login path (``/login/<code>``): opened once, it logs that browser
        in; unused, it expires after :data:`LINK_LIFETIME_S`."""
        code = secrets.token_urlsafe(24)
        now = time.monotonic()
        with self._lock:
            for old in [c for c, expiry in self._codes.items() if expiry < now]:
                del self._codes[old]
            while len(self._codes) >= _MAX_CODES:
                self._codes.pop(next(iter(self._codes)))
            self._codes[code] = now + LINK_LIFETIME_S
        return f"/login/{code}"

    def _redeem(self, code: str) -> str | None:
        with self._lock:
            expiry = self._codes.pop(code, None)
            if expiry is None or expiry < time.monotonic():
                return None
            session = secrets.token_urlsafe(32)
            if len(self._sessions) >= _MAX_SESSIONS:
                self._sessions.pop()
            self._sessions.add(session)
            return session

    # ------------------------------------------------------------------ the handshake
    def check_request(self, connection: Any, request: Request) -> Response | None:
        """websockets ``process_request``: refuse a foreign ``Host`` or ``Origin``, answer a
        login link; ``None`` lets viser serve the request."""
        port = int(connection.local_address[1])
        hosts = {f"127.0.0.1:{port}", f"localhost:{port}"}
        host_values = request.headers.get_all("Host")
        if len(host_values) != 1 or host_values[0].lower() not in hosts:
            logger.warning("console request refused: Host %s", _printable(str(host_values)))
            return connection.respond(http.HTTPStatus.FORBIDDEN, "refused: unknown Host\n")
        origins = request.headers.get_all("Origin")
        upgrade = request.headers.get("Upgrade", "").lower() == "websocket"
        if upgrade and (len(origins) > 1 or (origins and origins[0].rstrip("/").lower()
                                             not in {f"http://{h}" for h in hosts})):
            logger.warning("console WebSocket refused: Origin %s", _printable(str(origins)))
            return connection.respond(http.HTTPStatus.FORBIDDEN, "refused: foreign Origin\n")
        path = request.path.partition("?")[0]
        if path.startswith("/login/"):
            session = self._redeem(path[len("/login/"):])
            if session is None:
                logger.warning("console login link refused (used, expired or unknown)")
                return connection.respond(http.HTTPStatus.FORBIDDEN,
                                          "this login link was used or has expired; "
                                          "log in with the token in the console\n")
            response: Response = connection.respond(http.HTTPStatus.SEE_OTHER, "logged in\n")
            response.headers["Location"] = "/"
            response.headers["Set-Cookie"] = (f"{self.cookie_name}={session}; Path=/; "
                                              "HttpOnly; SameSite=Strict")
            response.headers["Cache-Control"] = "no-store"
            logger.info("console logged in by a one-time link")
            return response
        return None

    # ------------------------------------------------------------------ tabs
    def allows(self, client_id: int) -> bool:
        """Whether viser client ``client_id`` has logged in (by form, or by the session cookie
        its WebSocket handshake carried)."""
        with self._lock:
            if client_id in self._clients:
                return True
        session = self._session_of(client_id)
        with self._lock:
            if session is not None and session in self._sessions:
                self._clients.add(client_id)
                return True
        return False

    def _session_of(self, client_id: int) -> str | None:
        server = self._viser
        live = getattr(getattr(server, "_websock_server", None), "_live_connections", None)
        connection = live.get(client_id) if isinstance(live, dict) else None
        request = getattr(connection, "request", None)
        if request is None:
            return None
        cookie: SimpleCookie = SimpleCookie()
        with contextlib.suppress(Exception):
            cookie.load(request.headers.get("Cookie", ""))
        morsel = cookie.get(self.cookie_name)
        return morsel.value if morsel is not None else None

    def forget(self, client_id: int) -> None:
        """A tab closed: its login ends with it (the cookie's session stays for a reload)."""
        with self._lock:
            self._clients.discard(client_id)

    def login(self, client_id: int, typed: str) -> tuple[bool, str]:
        """Log tab ``client_id`` in with the token it typed; ``(ok, message for the tab)``."""
        now = time.monotonic()
        with self._lock:
            while self._failures and now - self._failures[0] > FAILURE_WINDOW_S:
                self._failures.popleft()
            if len(self._failures) >= MAX_FAILURES:
                wait = FAILURE_WINDOW_S - (now - self._failures[0])
                logger.warning("console login refused: %d wrong tokens in %.0f s",
                               len(self._failures), FAILURE_WINDOW_S)
                return False, f"too many wrong tokens; try again in {wait:.0f} s"
        typed = typed.strip()
        if self._token is not None:
            ok = bool(typed) and hmac.compare_digest(typed.encode(), self._token.encode())
        else:
            ok = bool(typed) and self._check_token is not None and self._check_token(typed)
        with self._lock:
            if not ok:
                self._failures.append(now)
                logger.warning("console login with a wrong token (tab %d)", client_id)
                return False, "wrong token"
            self._clients.add(client_id)
            adopt = self._token is None
            if adopt:
                self._token = typed
        if adopt and self._on_token is not None:
            self._on_token(typed)
        logger.info("console tab %d logged in", client_id)
        return True, "logged in"

    # ------------------------------------------------------------------ viser
    def attach(self, server: viser.ViserServer) -> None:
        """Gate ``server``'s shared GUI and scene behind the login and give every tab that
        has not logged in a login form of its own."""
        self._viser = server
        infra = server._websock_server
        dispatch = infra._handle_incoming_message

        async def gated(client_id: Any, message: Any) -> None:
            if not self.allows(int(client_id)):
                self.dropped += 1
                return
            await dispatch(client_id, message)

        infra._handle_incoming_message = gated  # type: ignore[method-assign]
        server.on_client_connect(self._show_login)
        server.on_client_disconnect(lambda client: self.forget(client.client_id))

    def _show_login(self, client: viser.ClientHandle) -> None:
        if self.allows(client.client_id):
            return
        gui = client.gui
        note = gui.add_markdown("**Log in to command the robot**: enter the control token "
                                "(printed when the robot server started).", order=-200)
        field = gui.add_text("Control token", initial_value="", order=-199)
        button = gui.add_button("Log in", color="green", order=-198)

        @button.on_click
        def _(_event: viser.GuiEvent) -> None:
            typed = field.value
            field.value = ""  # type: ignore[misc]  # the token does not stay on screen
            ok, message = self.login(client.client_id, typed)
            client.add_notification("Console login", message, color="green" if ok else "red",
                                    auto_close_seconds=5.0)
            if ok:
                for handle in (note, field, button):
                    handle.remove()


_serve_lock = threading.Lock()


@contextlib.contextmanager
def _guarding_serve(auth: ConsoleAuth) -> Iterator[None]:
    """While viser starts (under a lock), every websockets ``serve`` gets ``auth``'s check in
    front of its own ``process_request`` (viser retries the next port with a new ``serve``)."""
    original = websockets.asyncio.server.serve

    def guarded(*args: Any, **kwargs: Any) -> Any:
        inner = kwargs.get("process_request")

        def process_request(connection: Any, request: Request) -> Any:
            refusal = auth.check_request(connection, request)
            if refusal is not None:
                return refusal
            return inner(connection, request) if inner is not None else None

        kwargs["process_request"] = process_request
        return original(*args, **kwargs)

    with _serve_lock:
        websockets.asyncio.server.serve = guarded  # type: ignore[assignment,misc]
        try:
            yield
        finally:
            websockets.asyncio.server.serve = original  # type: ignore[misc]


def guarded_viser(port: int, auth: ConsoleAuth) -> viser.ViserServer:
    """A viser server on 127.0.0.1 whose handshake and messages go through ``auth``."""
    with _guarding_serve(auth), contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    auth.attach(server)
    return server
