"""The ``/ws/headset`` handler: the handshake, then frames in and messages out.

:class:`HeadsetEndpoint` does the I/O of the handshake: it reads the first frame,
hands it to :func:`study.sansio.handshake.accept` (which decides, sans I/O, the
welcome or the refusal), sends what that says and hands the link to the session;
then it reads frames (heartbeats answered at once, the rest queued in order for
one worker) and logs every line with its connection id.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
from collections.abc import Callable, Sequence
from typing import Any

from aiohttp import WSMsgType, web

from study.sansio.codec import (
    TRANSPORT_LIMIT_BYTES,
    ClientMessage,
    Codec,
    ErrorCode,
    Heartbeat,
    ProtocolViolation,
    RefusalCode,
    announced_protocol_version,
    encode,
)
from study.sansio.handshake import Accepted, Refusal, ServerConfig, accept, read_hello
from study.sansio.outgoing import Refused, ServerError
from study.server import edge
from study.server.hub import SessionHub
from study.server.runtime import SessionRuntime

log = logging.getLogger("study.server")

WAITING_REFUSALS = frozenset({RefusalCode.NOT_STARTED, RefusalCode.DEVICE_BUSY})
"""Refusals of a headset that waits for the experimenter (a start, Allow) and knocks again."""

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
        now: Callable[[], float] = time.monotonic,
    ):
        self.hub = hub
        self.sessions_from_console = sessions_from_console
        self.runtimes = {r.participant: r for r in runtimes}
        self.by_session_id = {r.session_id: r for r in runtimes}
        self.config = config
        self.codec = codec
        self._ids = itertools.count(1)
        self.now = now
        """The handshake's clock (s): the grace window after a drop and the console's Allow."""

    def add(self, runtime: SessionRuntime) -> None:
        """Serve one more session (started from the console's Before-the-session card)."""
        self.runtimes[runtime.participant] = runtime
        self.by_session_id[runtime.session_id] = runtime

    async def handle(self, request: web.Request) -> web.WebSocketResponse:
        # No permessage-deflate: states are small, the LAN is fast, and deflate costs CPU per frame.
        # aiohttp closes a frame of max_msg_size bytes or more; the protocol closes only above
        # TRANSPORT_LIMIT_BYTES (a frame of exactly 1 MiB is answered frame_too_large).
        ws = web.WebSocketResponse(
            max_msg_size=TRANSPORT_LIMIT_BYTES + 1, autoping=True, compress=False
        )
        await ws.prepare(request)
        connection_id = f"c{next(self._ids)}"
        clog = ConnectionLog(log, {"connection_id": connection_id})
        # Per connection at DEBUG: a waiting headset connects every few seconds (xvr serve's
        # status line shows it); the hello and the refusals name the peer.
        clog.debug("connected from %s", request.remote)
        runtime = await self._handshake(ws, clog, connection_id, request.remote)
        if runtime is None:
            return ws
        edge.settle(request)  # a paired headset: no longer counted against the idle caps
        try:
            await self._serve(ws, runtime, clog)
        finally:
            if runtime.connection is ws:
                runtime.connection = None
                runtime.dropped_at = self.now()
                self._publish_connection(runtime, connected=False)
            clog.info("disconnected (close code %s)", ws.close_code)
        return ws

    async def _refuse(
        self,
        ws: web.WebSocketResponse,
        clog: ConnectionLog,
        refusal: Refusal,
        *,
        level: int = logging.WARNING,
        remote: str | None = None,
    ) -> None:
        clog.log(level, "refused %s: %s (%s)", remote, refusal.code.value, refusal.reason)
        await ws.send_str(encode(refusal.message))
        await ws.close(code=refusal.code.close_code, message=refusal.code.value.encode())

    async def _handshake(
        self,
        ws: web.WebSocketResponse,
        clog: ConnectionLog,
        connection_id: str,
        remote: str | None = None,
    ) -> SessionRuntime | None:
        try:
            frame = await ws.receive(timeout=self.config.timeout_s)
        except TimeoutError:
            refusal = Refusal(RefusalCode.TIMEOUT, "no hello within the timeout")
            await self._refuse(ws, clog, refusal, remote=remote)
            return None
        if frame.type is not WSMsgType.TEXT:
            if frame.type in (
                WSMsgType.CLOSE,
                WSMsgType.CLOSING,
                WSMsgType.CLOSED,
                WSMsgType.ERROR,
            ):
                return None
            refusal = Refusal(RefusalCode.HELLO_REQUIRED, "the first frame must be a text hello")
            await self._refuse(ws, clog, refusal, remote=remote)
            return None
        hello = read_hello(self.codec.decode(frame.data), announced_protocol_version(frame.data))
        if isinstance(hello, Refusal):
            await self._refuse(ws, clog, hello, remote=remote)
            return None
        decision = accept(
            hello,
            [r.link() for r in self.runtimes.values()],
            self.config,
            connection_id=connection_id,
            now=self.now(),
            waiting_for_console=self.sessions_from_console,
        )
        if isinstance(decision, Refusal):
            if decision.code is RefusalCode.NOT_STARTED:  # expected: the console shows it
                self.hub.publish(
                    {"kind": "headset_waiting", "participant": None, "device_id": hello.device_id}
                )
            knocked = self.runtimes.get(decision.participant or "")
            if decision.knock is not None and knocked is not None:
                await knocked.note_knock(decision.knock)
            # A headset waiting for a start or for Allow knocks every few seconds: the console
            # and xvr serve's status line show it, the log only at DEBUG.
            waits = decision.code in WAITING_REFUSALS
            level = logging.DEBUG if waits else logging.WARNING
            await self._refuse(ws, clog, decision, level=level, remote=remote)
            return None
        runtime = self.runtimes[decision.participant]
        old, old_id = self._hand_over(runtime, ws, connection_id, decision)
        if old is not None and not old.closed:
            clog.info("replaces connection %s of %s", old_id, runtime.participant)
            replaced = Refused(RefusalCode.REPLACED, "a newer connection took over this session")
            with contextlib.suppress(ConnectionError, RuntimeError):
                await old.send_str(encode(replaced))
                await old.close(code=RefusalCode.REPLACED.close_code, message=b"replaced")
        await ws.send_str(encode(decision.welcome))
        clog.info(
            "hello from %s at %s (app %s): participant %s, %s",
            hello.device_id,
            remote,
            hello.app_version,
            runtime.participant,
            "resumed" if decision.resumed else "new link",
        )
        self._publish_connection(runtime, connected=True, resumed=decision.resumed)
        if decision.previous_device is not None:
            how = "allowed in the console" if decision.allowed else "with the session's secret"
            await runtime.log_takeover(
                "takeover",
                {
                    "device_id": hello.device_id,
                    "previous_device_id": decision.previous_device,
                    "allowed_by": "console" if decision.allowed else None,
                    "connection_id": connection_id,
                },
                f"headset {hello.device_id} took the session over from "
                f"{decision.previous_device} ({how})",
            )
        await runtime.note_hello(hello, connection_id, resumed=decision.resumed)
        return runtime

    @staticmethod
    def _hand_over(
        runtime: SessionRuntime,
        ws: web.WebSocketResponse,
        connection_id: str,
        decision: Accepted,
    ) -> tuple[web.WebSocketResponse | None, str | None]:
        """Give the session to the welcomed connection (no await between the decision and
        this, so two hellos cannot both be welcomed); returns the connection it replaces."""
        old, old_id = runtime.connection, runtime.connection_id
        runtime.connection, runtime.connection_id = ws, connection_id
        runtime.device_id, runtime.secret = decision.device_id, decision.secret
        runtime.dropped_at = None
        if decision.allowed:
            runtime.approval = None  # an approval is used once
        return old, old_id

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
                    silent = f"no frame for {self.config.timeout_s} s"
                    await self._refuse(ws, clog, Refusal(RefusalCode.TIMEOUT, silent))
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
                    failed = ServerError(
                        ack=runtime.session.state.last_seq,
                        code=ErrorCode.INTERNAL_ERROR,
                        reason="the server failed on this frame; "
                        "it is logged and the session goes on",
                        state=runtime.session.state.phase.value,
                        reply_to=getattr(message, "seq", None),
                    )
                    await ws.send_str(encode(failed))
                continue
            if result.violation is not None and result.records:
                # Past the session's per-code limit a rejection is only counted (no record).
                # The consoles show the session's own `rejected` event, the one recorded.
                clog.warning(
                    "rejected %s: %s", result.violation.code.value, result.violation.reason
                )
