"""The ``/ws/headset`` handler: the handshake, then frames in and messages out.

:class:`HeadsetEndpoint` picks the session a ``hello`` belongs to, refuses what
the handshake rules refuse (:mod:`study.server.handshake`), takes over a
session from the same device, reads frames (heartbeats answered at once, the
rest queued in order for one worker) and logs every line with its connection id.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
from collections.abc import Sequence
from typing import Any

from aiohttp import WSMsgType, web

from study import __version__
from study.server.codec import (
    PROTOCOL_VERSION,
    TRANSPORT_LIMIT_BYTES,
    ClientMessage,
    Codec,
    ErrorCode,
    Heartbeat,
    Hello,
    ProtocolViolation,
    RefusalCode,
    announced_protocol_version,
    encode,
)
from study.server.handshake import (
    NOT_STARTED_REASON,
    RECONNECT_DELAYS_S,
    SERVER_SILENCE_S,
    ServerConfig,
    check_hello,
    version_problem,
)
from study.server.hub import SessionHub
from study.server.runtime import SessionRuntime, TakeoverRequest

log = logging.getLogger("study.server")

FRAME_QUEUE = 256
"""Frames of one connection read but not yet processed; beyond it reading waits."""


class ConnectionLog(logging.LoggerAdapter[logging.Logger]):
    """Prefixes every line with the connection id, like websockets' per-connection loggers."""

    def process(self, msg: Any, kwargs: Any) -> tuple[Any, Any]:
        return f"[{self.extra['connection_id']}] {msg}", kwargs  # type: ignore[index]


class HeadsetEndpoint:
    """The ``/ws/headset`` handler: handshake, then frames in and messages out."""

    def __init__(
        self,
        runtimes: Sequence[SessionRuntime],
        config: ServerConfig,
        codec: Codec,
        hub: SessionHub,
        *,
        sessions_from_console: bool = False,
    ):
        self.hub = hub
        self.sessions_from_console = sessions_from_console
        self.runtimes = {r.participant: r for r in runtimes}
        self.by_session_id = {r.session_id: r for r in runtimes}
        self.config = config
        self.codec = codec
        self._ids = itertools.count(1)

    def add(self, runtime: SessionRuntime) -> None:
        """Serve one more session (started from the console's Before-the-session card)."""
        self.runtimes[runtime.participant] = runtime
        self.by_session_id[runtime.session_id] = runtime

    def _pick(self, hello: Hello) -> SessionRuntime | tuple[RefusalCode, str]:
        free = [r for r in self.runtimes.values() if r.connection is None and r.finished is None]
        known = self.by_session_id.get(hello.session_id or "")
        running = any(r.finished is None for r in self.runtimes.values())
        if not self.runtimes or (self.sessions_from_console and known is None and not running):
            return RefusalCode.NOT_STARTED, NOT_STARTED_REASON
        # A headset that kept a finished session's id goes on to the next session, if any.
        if known is not None and (known.finished is None or not free):
            return known
        if hello.participant:
            runtime = self.runtimes.get(hello.participant)
            if runtime is None:
                return RefusalCode.NO_SESSION, (
                    f"participant {hello.participant!r} is not served here; "
                    f"this server runs {sorted(self.runtimes)}"
                )
            return runtime
        if len(self.runtimes) == 1:
            return next(iter(self.runtimes.values()))
        if not free:
            return RefusalCode.NO_SESSION, "every session here has a headset or is done"
        return free[0]

    async def handle(self, request: web.Request) -> web.WebSocketResponse:
        # No permessage-deflate: states are small, the LAN is fast, and deflate costs CPU per frame.
        ws = web.WebSocketResponse(
            max_msg_size=TRANSPORT_LIMIT_BYTES, autoping=True, compress=False
        )
        await ws.prepare(request)
        connection_id = f"c{next(self._ids)}"
        clog = ConnectionLog(log, {"connection_id": connection_id})
        clog.info("connected from %s", request.remote)
        runtime = await self._handshake(ws, clog, connection_id)
        if runtime is None:
            return ws
        try:
            await self._serve(ws, runtime, clog)
        finally:
            if runtime.connection is ws:
                runtime.connection = None
                self._publish_connection(runtime, connected=False)
            clog.info("disconnected (close code %s)", ws.close_code)
        return ws

    async def _refuse(
        self,
        ws: web.WebSocketResponse,
        clog: ConnectionLog,
        code: RefusalCode,
        reason: str,
        *,
        level: int = logging.WARNING,
    ) -> None:
        clog.log(level, "refused: %s (%s)", code.value, reason)
        await ws.send_str(encode({"type": "refused", "code": code.value, "reason": reason}))
        await ws.close(code=code.close_code, message=code.value.encode())

    async def _handshake(
        self,
        ws: web.WebSocketResponse,
        clog: ConnectionLog,
        connection_id: str,
    ) -> SessionRuntime | None:
        try:
            frame = await ws.receive(timeout=self.config.timeout_s)
        except TimeoutError:
            await self._refuse(ws, clog, RefusalCode.TIMEOUT, "no hello within the timeout")
            return None
        if frame.type is not WSMsgType.TEXT:
            if frame.type in (
                WSMsgType.CLOSE,
                WSMsgType.CLOSING,
                WSMsgType.CLOSED,
                WSMsgType.ERROR,
            ):
                return None
            await self._refuse(
                ws, clog, RefusalCode.HELLO_REQUIRED, "the first frame must be a text hello"
            )
            return None
        hello = self.codec.decode(frame.data)
        if not isinstance(hello, Hello):
            # The version is judged before the schema: a newer minor's hello may
            # carry fields this server does not know.
            announced = announced_protocol_version(frame.data)
            mismatch = version_problem(announced) if announced is not None else None
            if mismatch is not None and mismatch[0] is RefusalCode.VERSION_MISMATCH:
                await self._refuse(ws, clog, *mismatch)
                return None
            why = (
                hello.reason
                if isinstance(hello, ProtocolViolation)
                else f"got {type(hello).__name__}"
            )
            await self._refuse(
                ws, clog, RefusalCode.HELLO_REQUIRED, f"the first frame must be hello ({why})"
            )
            return None
        refusal = check_hello(hello, token=self.config.token)
        if refusal is not None:
            await self._refuse(ws, clog, *refusal)
            return None
        picked = self._pick(hello)
        if isinstance(picked, tuple):
            early = picked[0] is RefusalCode.NOT_STARTED  # expected: the console shows it waiting
            if early:
                self.hub.publish(
                    {"kind": "headset_waiting", "participant": None, "device_id": hello.device_id}
                )
            await self._refuse(ws, clog, *picked, level=logging.INFO if early else logging.WARNING)
            return None
        runtime = picked
        previous_device = runtime.device_id
        connected = runtime.connection is not None and not runtime.connection.closed
        if not runtime.admits(hello.device_id):
            await self._refuse_busy(ws, clog, runtime, hello.device_id)
            return None
        resumed = hello.session_id == runtime.session_id
        old, old_id = runtime.connection, runtime.connection_id
        runtime.connection, runtime.connection_id, runtime.device_id = (
            ws,
            connection_id,
            hello.device_id,
        )
        if old is not None and not old.closed:
            clog.info("replaces connection %s of %s", old_id, runtime.participant)
            replaced = {
                "type": "refused",
                "code": "replaced",
                "reason": "a newer connection took over this session",
            }
            with contextlib.suppress(ConnectionError, RuntimeError):
                await old.send_str(encode(replaced))
                await old.close(code=RefusalCode.REPLACED.close_code, message=b"replaced")
        ctx = runtime.session.ctx
        protocol = ctx.protocol
        await ws.send_str(
            encode(
                {
                    "type": "welcome",
                    "ack": runtime.session.state.last_seq,
                    "session_id": runtime.session_id,
                    "resumed": resumed,
                    "protocol_version": PROTOCOL_VERSION,
                    "server_version": __version__,
                    "study": ctx.plan.study,
                    "participant": runtime.participant,
                    "connection_id": connection_id,
                    "policy_hz": protocol.timing.policy_hz,
                    "drive_steps": protocol.timing.drive_steps,
                    "hold_s": protocol.timing.hold_s,
                    "lidar_rays": protocol.lidar.rays,
                    "lidar_range_m": protocol.lidar.range_m,
                    "heartbeat_s": self.config.heartbeat_s,
                    "timeout_s": self.config.timeout_s,
                    "max_frame_bytes": self.config.max_frame_bytes,
                    "clock_speed": ctx.clock_speed,
                    "reconnect_delays_s": list(RECONNECT_DELAYS_S),
                    "server_silence_s": SERVER_SILENCE_S,
                    "robot_radius_m": protocol.nav.robot.radius_m,
                }
            )
        )
        clog.info(
            "hello from %s (app %s): participant %s, %s",
            hello.device_id,
            hello.app_version,
            runtime.participant,
            "resumed" if resumed else "new link",
        )
        self._publish_connection(runtime, connected=True, resumed=resumed)
        if previous_device is not None and previous_device != hello.device_id:
            how = "allowed in the console" if connected else "no headset was connected"
            await runtime.log_takeover(
                "takeover",
                {
                    "device_id": hello.device_id,
                    "previous_device_id": previous_device,
                    "allowed_by": "console" if connected else None,
                    "connection_id": connection_id,
                },
                f"headset {hello.device_id} took the session over from {previous_device} ({how})",
            )
        await runtime.note_hello(hello, connection_id, resumed=resumed)
        return runtime

    async def _refuse_busy(
        self,
        ws: web.WebSocketResponse,
        clog: ConnectionLog,
        runtime: SessionRuntime,
        device_id: str,
    ) -> None:
        """``device_busy``: another headset has the session; the console may allow it."""
        connected_device = runtime.device_id
        runtime.takeover_request = TakeoverRequest(device_id, connected_device, runtime.clock())
        reason = (
            f"headset {connected_device} is connected to the session of {runtime.participant}; "
            "the experimenter can allow this headset to take it over in the console "
            "(then connect again)"
        )
        await runtime.log_takeover(
            "takeover_refused",
            {"device_id": device_id, "connected_device_id": connected_device},
            f"headset {device_id} asked to take the session over from {connected_device}: "
            "refused (device_busy) until you press Allow",
        )
        await self._refuse(ws, clog, RefusalCode.DEVICE_BUSY, reason)

    def _publish_connection(
        self, runtime: SessionRuntime, *, connected: bool, resumed: bool = False
    ) -> None:
        """Every link and every drop, in the participant's event log and on the consoles."""
        t = runtime.clock()
        link = {
            "connected": connected,
            "resumed": resumed,
            "connection_id": runtime.connection_id,
            "device_id": runtime.device_id,
        }
        runtime.record_link(link, t)
        runtime.hub.publish(
            {"kind": "connection", "participant": runtime.participant, "t": t, **link}
        )

    async def _serve(
        self, ws: web.WebSocketResponse, runtime: SessionRuntime, clog: ConnectionLog
    ) -> None:
        """Read frames; answer heartbeats at once and queue the rest for one worker, in order.

        The worker awaits each event's records (written in a thread) before the next
        event, so reading never waits for a disk: a heartbeat arriving while a trial is
        written is answered within milliseconds (``benchmarks/bench_heartbeat.py``).
        """
        queue: asyncio.Queue[tuple[ClientMessage | ProtocolViolation, float] | None] = (
            asyncio.Queue(maxsize=FRAME_QUEUE)
        )
        worker = asyncio.create_task(self._process(queue, ws, runtime, clog))
        try:
            while not worker.done():
                try:
                    frame = await ws.receive(timeout=self.config.timeout_s)
                except TimeoutError:
                    await self._refuse(
                        ws, clog, RefusalCode.TIMEOUT, f"no frame for {self.config.timeout_s} s"
                    )
                    return
                received_at = time.perf_counter()
                if frame.type is WSMsgType.TEXT:
                    message = self.codec.decode(frame.data)
                elif frame.type is WSMsgType.BINARY:
                    message = ProtocolViolation(
                        ErrorCode.MALFORMED_JSON, "binary frame; send JSON as a text frame"
                    )
                else:
                    if frame.type is WSMsgType.ERROR:
                        clog.warning("transport error: %s", ws.exception())
                    return
                if runtime.connection is not ws:
                    return
                if isinstance(message, Heartbeat):
                    await runtime.heartbeat(message)
                else:
                    await queue.put((message, received_at))
        finally:
            # Frames already read are still processed, as if read one at a time; a write in
            # progress is never cancelled (its thread would go on without the lock).
            if not worker.done():
                await queue.put(None)
            await asyncio.shield(worker)

    async def _process(
        self,
        queue: asyncio.Queue[tuple[ClientMessage | ProtocolViolation, float] | None],
        ws: web.WebSocketResponse,
        runtime: SessionRuntime,
        clog: ConnectionLog,
    ) -> None:
        while (item := await queue.get()) is not None:
            message, received_at = item
            if runtime.connection is not ws:
                continue  # a newer connection took over: its headset resends what counts
            try:
                result = await runtime.receive(message, received_at)
            except Exception:
                frame_type = getattr(message, "message_type", type(message).__name__)
                clog.exception("internal error on a %s frame", frame_type)
                runtime.hub.publish(
                    {
                        "kind": "log",
                        "participant": runtime.participant,
                        "t": runtime.clock(),
                        "level": "error",
                        "message": f"internal error on a {frame_type} frame "
                        f"[{runtime.connection_id}]; see the server's log",
                    }
                )
                with contextlib.suppress(ConnectionError, RuntimeError):
                    await ws.send_str(
                        encode(
                            {
                                "type": "error",
                                "ack": runtime.session.state.last_seq,
                                "code": ErrorCode.INTERNAL_ERROR.value,
                                "reason": "the server failed on this frame; "
                                "it is logged and the session goes on",
                                "state": runtime.session.state.phase.value,
                                "reply_to": getattr(message, "seq", None),
                            }
                        )
                    )
                continue
            if result.violation is not None and result.records:
                # Past the session's per-code limit a rejection is only counted (no record).
                # The consoles show the session's own `rejected` event, the one recorded.
                clog.warning(
                    "rejected %s: %s", result.violation.code.value, result.violation.reason
                )
