"""The hub: every connected client, the control lease, the command path and the telemetry pump.

Everything here runs on the server's event loop. A command is parsed, checked against the
lease, handed to ``RobotSystem.submit`` (which checks it synchronously and never waits on
hardware) and acknowledged, in the order received. ``SetFoothold`` (inverse kinematics and
statics under the robot's lock, ~10 ms) is submitted from a command thread instead, and every
command (or stop) that arrives while one is in flight waits behind it there, so the order holds
and the loop stays free; at most 8 wait (then ``busy``). Nothing outlives its connection, so
nothing is ever replayed to a new one. Two tasks run beside the clients: the telemetry pump
(robot snapshot → every client and the recorder, at the configured rate) and the lease watchdog
(a controller silent for the heartbeat timeout stops the robot and loses the lease).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
import uuid
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from app import protocol
from app.climb._planner_process import PlannerProcess
from app.server._clients import ClientSession
from app.server._commands import to_robot_command
from app.server._guard import TokenGuard, printable, redact
from app.server._lease import ControlLease, LeaseRefused
from app.server._planner import PlanExecutor
from app.server._recorder import SessionRecorder
from app.server._robot_link import RobotLink
from app.server._settings import ServerSettings
from app.server._telemetry import telemetry_from_state
from robot.control import commands as robot_commands

__all__ = ["ServerHub"]

logger = logging.getLogger(__name__)

_WATCHDOG_PERIOD_S = 0.02
_MAX_PENDING_PREVIEWS = 4
_MAX_PENDING_COMMANDS = 8


class ServerHub:
    """Clients, lease, command dispatch and telemetry for one server (one session)."""

    def __init__(self, settings: ServerSettings, robot: RobotLink,
                 recorder: SessionRecorder | None) -> None:
        self.settings = settings
        self.robot = robot
        self.recorder = recorder
        self.session_id = uuid.uuid4().hex[:12]
        self.lease = ControlLease(settings.token, settings.heartbeat_timeout_s)
        self.clients: dict[str, ClientSession] = {}
        self.submitted: Counter[str] = Counter()
        """Commands handed to the robot, by protocol type (what reached ``submit``)."""
        self.telemetry_sent = 0
        self.last_telemetry: protocol.Telemetry | None = None
        self.swing_limb: protocol.LimbName | None = None
        self._ids = itertools.count(1)
        self._started_s = time.monotonic()
        self._faults: tuple[protocol.FaultReport, ...] = ()
        self._tasks: list[asyncio.Task[None]] = []
        self._preview_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="preview")
        self._previews_pending = 0
        self.planner: PlanExecutor | None = None
        """Supervised climbing (planner, #12); made in :meth:`start` once the wall is scored."""
        self._command_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="commands")
        self._commands_pending = 0
        self.tokens = TokenGuard(settings.bad_token_limit, settings.bad_token_window_s)
        self.frames_refused = 0
        """Frames the app read and refused as invalid (a frame uvicorn refused is not one)."""

    # ------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Start the telemetry pump and the lease watchdog (the robot is already running)."""
        loop = asyncio.get_running_loop()
        if self.robot.running:
            planner = self.robot.climb_planner()
            # planning in its own process: in this one it would take the GIL from the bus
            worker = PlannerProcess(planner) if planner is not None else None
            self.planner = PlanExecutor(worker, self.robot.state, self._submit_planned)
        self._tasks = [loop.create_task(self._pump_telemetry(), name="telemetry"),
                       loop.create_task(self._watch_lease(), name="lease-watchdog")]

    async def stop(self) -> None:
        """Stop the tasks and close every client."""
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        for client in list(self.clients.values()):
            await client.stop_sender()
            with contextlib.suppress(Exception):
                await client.websocket.close(code=1001)
        self.clients.clear()
        if self.planner is not None:
            self.planner.close()
        self._preview_pool.shutdown(wait=True, cancel_futures=True)
        self._command_pool.shutdown(wait=True, cancel_futures=True)

    def uptime_s(self) -> float:
        """Seconds since the session started."""
        return time.monotonic() - self._started_s

    # ------------------------------------------------------------------ connections

    def observers(self) -> int:
        """Connected clients that never showed the token."""
        return sum(1 for c in self.clients.values() if not c.authenticated)

    def connect(self, websocket: Any, first_frame: str | bytes, address: str = "?"
                ) -> ClientSession | protocol.HelloRefused:
        """Check the hello; return the new client or the refusal to send before closing.

        A hello with a token from an address that guessed too many wrong ones is refused
        ``rate_limited`` before the token is compared; a hello without one is refused ``busy``
        once ``max_observers`` watch (the slots left are the operator's)."""
        client_id = f"client-{next(self._ids)}"
        try:
            hello = protocol.parse_client_message(first_frame)
        except protocol.ProtocolError as exc:
            self._record_invalid(client_id, first_frame, exc.code, str(exc))
            return protocol.HelloRefused(code=exc.code, message=f"first message: {exc}")
        refusal = None
        if isinstance(hello, protocol.Hello) and hello.token is not None \
                and self.tokens.throttled(address):
            refusal = protocol.HelloRefused(
                code=protocol.RefusalCode.RATE_LIMITED,
                message="too many wrong tokens from this address; try again later")
        elif not isinstance(hello, protocol.Hello):
            refusal = protocol.HelloRefused(
                code=protocol.RefusalCode.HELLO_REQUIRED,
                message=f"first message must be a hello, got {hello.type}")
        elif hello.version != protocol.PROTOCOL_VERSION:
            refusal = protocol.HelloRefused(
                code=protocol.RefusalCode.WRONG_VERSION,
                message=f"server speaks protocol {protocol.PROTOCOL_VERSION}, "
                f"the client {hello.version}")
        elif hello.token is not None and not self.lease.token_ok(hello.token):
            self.tokens.failed(address, f"hello of {client_id} ({printable(hello.client)})")
            refusal = protocol.HelloRefused(
                code=protocol.RefusalCode.BAD_TOKEN,
                message="wrong control token (connect without one to watch)")
        elif hello.token is None and self.observers() >= self.settings.max_observers:
            refusal = protocol.HelloRefused(
                code=protocol.RefusalCode.BUSY,
                message=f"{self.settings.max_observers} observers already watch; try later")
        if refusal is not None:
            shown = hello.model_dump_json(exclude={"token"})
            self._record_invalid(client_id, shown, refusal.code, refusal.message)
            return refusal
        assert isinstance(hello, protocol.Hello)
        self._record("/client/command", client_id, hello.model_dump(exclude={"token"}))
        client = ClientSession(client_id, websocket, name=hello.client,
                               authenticated=hello.token is not None, address=address)
        self.clients[client_id] = client
        client.start_sender()
        reason = ""
        if client.authenticated and not hello.observe:
            try:
                self.lease.acquire(client_id, hello.token, time.monotonic())
                client.controller = True
                self._record("/lease", None, {"holder": client_id, "event": "granted"})
            except LeaseRefused as exc:
                reason = str(exc)
        role: protocol.Role = "controller" if client.controller else "observer"
        client.send_reply(protocol.encode(protocol.Welcome(
            session_id=self.session_id, role=role,
            telemetry_rate_hz=self.settings.telemetry_rate_hz,
            wall_incline_deg=self.settings.incline_deg)))
        client.send_reply(protocol.encode(protocol.LeaseState(
            role=role, controlled=self.lease.holder is not None, reason=reason)))
        logger.info("%s connected from %s (%s, %s)", client_id, printable(address),
                    printable(hello.client) or "unnamed", role)
        if client.controller:
            self._broadcast_lease(except_id=client_id, reason=f"{client_id} took control")
        return client

    async def disconnect(self, client: ClientSession) -> None:
        """Forget a client; a controller that leaves stops the robot and frees the lease."""
        self.clients.pop(client.client_id, None)
        await client.stop_sender()
        if self.lease.release(client.client_id):
            self._stop_robot(f"controller {client.client_id} disconnected")
            self._record("/lease", None, {"holder": None, "event": "controller disconnected"})
            self._broadcast_lease(reason="the controller disconnected")
        logger.info("%s disconnected", client.client_id)

    # ------------------------------------------------------------------ commands

    def handle_frame(self, client: ClientSession, raw: str | bytes) -> None:
        """Parse, check, submit and acknowledge one client frame (never raises)."""
        try:
            message = protocol.parse_client_message(raw)
        except protocol.ProtocolError as exc:
            self._record_invalid(client.client_id, raw, exc.code, str(exc))
            self._ack(client, exc.message_id, exc.message_type, exc.code, str(exc))
            return
        if isinstance(message, protocol.Hello):
            self._record("/client/command", client.client_id, message.model_dump(exclude={"token"}))
            self._ack(client, None, "hello", protocol.RefusalCode.HELLO_REQUIRED,
                      "hello was already accepted on this connection")
            return
        self._record("/client/command", client.client_id,
                     message.model_dump(exclude={"token"} if message.type == "take_control"
                                        else None))
        now = time.monotonic()
        holds = self.lease.renew(client.client_id, now)
        client.controller = holds
        try:
            self._dispatch(client, message, holds, now)
        except Exception as exc:  # a bug must not take the server down; say what happened
            logger.exception("command %s from %s failed", message.type, client.client_id)
            self._ack(client, message.id, message.type, protocol.RefusalCode.INTERNAL_ERROR,
                      f"the server failed on this command: {type(exc).__name__}")

    def _dispatch(self, client: ClientSession, message: protocol.Command, holds: bool,
                  now: float) -> None:
        if isinstance(message, protocol.TakeControl):
            self._take_control(client, message, now)
            return
        if isinstance(message, protocol.PreviewFoothold):
            self._preview(client, message)
            return
        if isinstance(message, protocol.SuggestFootholds | protocol.PlanClimb):
            self._plan_request(client, message)  # planner (#12): computed like a preview
            return
        if isinstance(message, protocol.Stop) and client.authenticated:
            pass  # anyone with the token may stop the robot, lease or not
        elif not holds:
            code = protocol.RefusalCode.NO_LEASE
            why = ("you are observing; send take_control with the token to command"
                   if self.lease.holder is None else "another client holds control")
            self._ack(client, message.id, message.type, code, why)
            return
        if isinstance(message, protocol.Heartbeat):
            self._ack(client, message.id, message.type, None, "alive")
            return
        if not self.robot.running:
            self._ack(client, message.id, message.type,
                      protocol.RefusalCode.ROBOT_UNAVAILABLE, "the robot system is not running")
            return
        if isinstance(message, protocol.ExecutePlan | protocol.PlanControl):
            self._supervise(client, message)  # planner (#12)
            return
        try:
            command = to_robot_command(message)
        except ValueError as exc:
            self._ack(client, message.id, message.type,
                      protocol.RefusalCode.INVALID_VALUE, str(exc))
            return
        if self._commands_pending >= _MAX_PENDING_COMMANDS:
            self._ack(client, message.id, message.type, protocol.RefusalCode.BUSY,
                      f"{self._commands_pending} commands are being checked; send again")
            return
        self.submitted[message.type] += 1
        if isinstance(message, protocol.SetFoothold) or self._commands_pending:
            # IK and statics take ~10 ms under the robot's lock: in the command thread, not
            # on the loop; every command after it waits its turn there, so the order holds
            self._commands_pending += 1
            future = asyncio.get_running_loop().run_in_executor(self._command_pool,
                                                                self.robot.submit, command)
            future.add_done_callback(lambda done: self._submitted(client, message, done))
            return
        self._answer(client, message, self.robot.submit(command))

    def _submitted(self, client: ClientSession, message: protocol.Command,
                   done: asyncio.Future[Any]) -> None:
        self._commands_pending -= 1
        try:
            result = done.result()
        except Exception as exc:
            logger.exception("command %s from %s failed", message.type, client.client_id)
            self._ack(client, message.id, message.type, "internal_error",
                      f"the server failed on this command: {type(exc).__name__}")
            return
        self._answer(client, message, result)

    def _answer(self, client: ClientSession, message: protocol.Command, result: Any) -> None:
        if result.accepted and isinstance(message, protocol.SelectSwingLimb):
            self.swing_limb = message.limb
        if isinstance(message, protocol.Stop) and self.planner is not None:
            self.planner.pause("STOP from the operator")
        self._ack(client, message.id, message.type, None if result.accepted else result.code,
                  result.message)

    def _take_control(self, client: ClientSession, message: protocol.TakeControl,
                      now: float) -> None:
        if not client.authenticated and self.tokens.throttled(client.address):
            self._ack(client, message.id, message.type, protocol.RefusalCode.RATE_LIMITED,
                      "too many wrong tokens from this address; try again later")
            client.close_soon()
            return
        if not self.lease.token_ok(message.token):
            if not client.authenticated:  # a client that showed the token guesses nothing
                client.bad_tokens += 1
                self.tokens.failed(client.address, f"take_control of {client.client_id} "
                                   f"({printable(client.name)})")
            self._ack(client, message.id, message.type, protocol.RefusalCode.BAD_TOKEN,
                      "control needs the token the server printed at start")
            if client.bad_tokens >= self.settings.bad_token_limit:
                client.close_soon()
            return
        try:
            self.lease.acquire(client.client_id, message.token, now)
        except LeaseRefused as exc:
            self._ack(client, message.id, message.type, exc.code, str(exc))
            return
        client.authenticated = client.controller = True
        self._record("/lease", None, {"holder": client.client_id, "event": "granted"})
        self._ack(client, message.id, message.type, None, "you hold control")
        self._broadcast_lease(reason=f"{client.client_id} took control")

    def _preview(self, client: ClientSession, message: protocol.PreviewFoothold) -> None:
        """Acknowledge at once; compute in the preview thread (IK and statics take ~10 ms, too
        long for the event loop) and send the :class:`~app.protocol.FootholdPreview` after."""
        if not self.robot.running:
            self._ack(client, message.id, message.type,
                      protocol.RefusalCode.ROBOT_UNAVAILABLE, "the robot system is not running")
            return
        if self._previews_pending >= _MAX_PENDING_PREVIEWS:
            self._ack(client, message.id, message.type, protocol.RefusalCode.BUSY,
                      f"{self._previews_pending} previews are being computed; ask again")
            return
        self._ack(client, message.id, message.type, None, "preview follows")
        self._previews_pending += 1
        future = asyncio.get_running_loop().run_in_executor(self._preview_pool,
                                                            self.robot.preview, message)
        future.add_done_callback(lambda done: self._send_preview(client, message, done))

    def _send_preview(self, client: ClientSession, message: protocol.PreviewFoothold,
                      done: asyncio.Future[protocol.FootholdPreview]) -> None:
        self._previews_pending -= 1
        try:
            preview = done.result()
        except Exception as exc:
            logger.exception("preview %s failed", message.id)
            preview = protocol.FootholdPreview(
                id=message.id, limb=message.limb, point_world_m=message.point_world_m,
                reachable=False, feasible=False, code=protocol.RefusalCode.INTERNAL_ERROR.value,
                message=f"the preview failed: {type(exc).__name__}: {exc}")
        self._record("/server/preview", client.client_id, preview.model_dump())
        if client.client_id in self.clients:
            client.send_reply(protocol.encode(preview))

    # ------------------------------------------------------------------ planner (#12)

    def _submit_planned(self, command: robot_commands.Command) -> Any:
        """The executor's commands: the same ``submit`` (and count) as an operator's."""
        self.submitted[f"planner:{type(command).__name__}"] += 1
        result = self.robot.submit(command)
        # recorded as the commands of a client named "planner" (the recorder's topics are
        # fixed): what it sent and how the robot answered
        self._record("/client/command", "planner", {"type": type(command).__name__,
                                                    "command": repr(command)})
        self._record("/server/ack", "planner", {"command": type(command).__name__,
                                                "accepted": result.accepted,
                                                "code": result.code, "message": result.message})
        return result

    def _plan_request(self, client: ClientSession,
                      message: protocol.SuggestFootholds | protocol.PlanClimb) -> None:
        """Acknowledge, compute in the preview thread, then send the answer with the same id."""
        planner = self.planner
        if not self.robot.running or planner is None:
            self._ack(client, message.id, message.type,
                      protocol.RefusalCode.ROBOT_UNAVAILABLE, "the robot system is not running")
            return
        if message.goal_world_m is not None and message.up_m is not None:
            self._ack(client, message.id, message.type, protocol.RefusalCode.INVALID_VALUE,
                      "give goal_world_m or up_m, not both")
            return
        if self._previews_pending >= _MAX_PENDING_PREVIEWS:
            self._ack(client, message.id, message.type, protocol.RefusalCode.BUSY,
                      f"{self._previews_pending} requests are being computed; ask again")
            return
        self._ack(client, message.id, message.type, None, "answer follows")
        self._previews_pending += 1
        work = planner.suggest if isinstance(message, protocol.SuggestFootholds) else planner.plan
        future = asyncio.get_running_loop().run_in_executor(
            self._preview_pool, work, message)  # type: ignore[arg-type]

        def send(done: asyncio.Future[Any]) -> None:
            self._previews_pending -= 1
            try:
                answer = done.result()
            except Exception as exc:
                logger.exception("%s %s failed", message.type, message.id)
                self._ack(client, message.id, message.type, "internal_error",
                          f"{message.type} failed: {type(exc).__name__}: {exc}")
                return
            self._record("/server/preview", client.client_id, answer.model_dump())
            if client.client_id in self.clients:
                client.send_reply(protocol.encode(answer))

        future.add_done_callback(send)

    def _supervise(self, client: ClientSession,
                   message: protocol.ExecutePlan | protocol.PlanControl) -> None:
        if self.planner is None:
            self._ack(client, message.id, message.type,
                      protocol.RefusalCode.ROBOT_UNAVAILABLE, "no planner on this server")
            return
        if isinstance(message, protocol.ExecutePlan):
            ok, text = self.planner.execute(message.mode)
        else:
            ok, text = self.planner.control(message.action)
        self._ack(client, message.id, message.type, None if ok else "bad_command", text)

    def _ack(self, client: ClientSession, message_id: str | None, kind: str | None,
             code: str | None, text: str) -> None:
        """Answer a command: accepted when ``code`` is ``None``, else refused with ``code``."""
        ack = protocol.Ack(id=message_id, command=kind, accepted=code is None,
                           code=None if code is None else str(code), message=text)
        self._record("/server/ack", client.client_id, ack.model_dump())
        client.send_reply(protocol.encode(ack))

    # ------------------------------------------------------------------ lease

    def _broadcast_lease(self, *, except_id: str | None = None, reason: str = "") -> None:
        controlled = self.lease.holder is not None
        for client in self.clients.values():
            if client.client_id == except_id:
                continue
            client.controller = self.lease.is_holder(client.client_id)
            role: protocol.Role = "controller" if client.controller else "observer"
            client.send_reply(protocol.encode(protocol.LeaseState(role=role, controlled=controlled,
                                                                  reason=reason)))

    def _stop_robot(self, why: str) -> None:
        if not self.robot.running:
            return
        self.submitted["stop"] += 1
        if self.planner is not None:
            self.planner.pause(why)
        if self._commands_pending:  # after the commands in flight, or a step would follow it
            self._commands_pending += 1
            future = asyncio.get_running_loop().run_in_executor(
                self._command_pool, self.robot.submit, robot_commands.Stop())

            def stopped(done: asyncio.Future[Any]) -> None:
                self._commands_pending -= 1
                logger.warning("robot stopped: %s (%s)", why,
                               "failed" if done.exception() else done.result().message)

            future.add_done_callback(stopped)
            return
        result = self.robot.submit(robot_commands.Stop())
        logger.warning("robot stopped: %s (%s)", why, result.message or result.code)

    async def _watch_lease(self) -> None:
        """Expire a silent controller's lease and stop the robot.

        After a tick that came late (the loop itself was starved, or the host paused), the
        check waits one more tick: the controller's heartbeats that queued in its socket meanwhile
        are read first, so the server's own stall is not taken for the operator's silence; if
        the lease still expires, the reason names the stall too (a true reason)."""
        loop = asyncio.get_running_loop()
        last = loop.time()
        stalled_s, stalled_at = 0.0, -1e9
        deferred = False
        while True:
            await asyncio.sleep(_WATCHDOG_PERIOD_S)
            now = loop.time()
            late = now - last - _WATCHDOG_PERIOD_S
            last = now
            if late > 0.1:
                stalled_s, stalled_at = late, now
                logger.warning("the server's event loop stalled %.2f s", late)
                if not deferred:  # one tick at most: a loop stalled for good still stops
                    deferred = True
                    continue
            deferred = False
            expired = self.lease.expire(time.monotonic())
            if expired is None:
                continue
            timeout = self.settings.heartbeat_timeout_s
            stall = (f" (the server itself stalled {stalled_s:.2f} s)"
                     if now - stalled_at < timeout + 1.0 else "")
            self._stop_robot(f"no heartbeat from {expired} for {timeout} s{stall}")
            self._record("/lease", None, {"holder": None, "event": f"{expired} heartbeat lost"})
            self._broadcast_lease(reason="heartbeat lost: the robot stopped, control is free")

    # ------------------------------------------------------------------ telemetry

    async def _pump_telemetry(self) -> None:
        period = 1.0 / self.settings.telemetry_rate_hz
        loop = asyncio.get_running_loop()
        deadline = loop.time()
        seq = 0
        failing = ""
        while True:
            deadline += period
            delay = deadline - loop.time()
            if delay < -period:  # fell behind (a long GC pause): skip, do not burst
                deadline = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))
            if not self.robot.running:
                continue
            try:
                state = self.robot.state()
                telemetry = telemetry_from_state(
                    state, seq=seq, time_s=self.uptime_s(), swing_limb=self.swing_limb,
                    controlled=self.lease.holder is not None)
            except Exception as exc:
                if repr(exc) != failing:  # once per distinct failure, not 50 times a second
                    logger.exception("telemetry snapshot failed")
                    failing = repr(exc)
                continue
            failing = ""
            if self.planner is not None:
                progress = self.planner.progress()
                if progress is not None:
                    telemetry = telemetry.model_copy(update={"climb": progress})
            seq += 1
            self.last_telemetry = telemetry
            text = protocol.encode(telemetry)
            for client in self.clients.values():
                client.send_telemetry(text)
            self.telemetry_sent += 1
            if self.recorder is not None:
                self.recorder.log("/telemetry", text)
            faults = telemetry.faults
            if faults != self._faults:
                self._faults = faults
                self._record("/faults", None, {"faults": [f.model_dump() for f in faults]})

    # ------------------------------------------------------------------ recording

    def _record(self, topic: str, client_id: str | None, message: dict[str, Any]) -> None:
        if self.recorder is None:
            return
        if topic in {"/client/command", "/server/ack", "/server/preview"}:
            self.recorder.log(topic, {"client": client_id or "", "message": message})
        else:
            self.recorder.log(topic, message)

    def _record_invalid(self, client_id: str, raw: str | bytes, code: str, reason: str) -> None:
        """Record a refused frame with every token in it redacted (before it is cut: a cut
        must not leave half a token)."""
        self.frames_refused += 1
        if self.recorder is None:
            return
        text = raw if isinstance(raw, str) else raw.decode("utf-8", "replace")
        token = self.settings.token
        self.recorder.log("/client/invalid", {"client": client_id,
                                              "raw": redact(text, token)[:2048],
                                              "code": str(code),
                                              "reason": redact(reason, token)})
