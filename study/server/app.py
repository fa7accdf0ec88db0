"""The thin asyncio server: aiohttp WebSockets around the sans-I/O codec and session.

``/ws/headset`` speaks ``protocols/headset-protocol.md``. The experimenter
console is a view on the server's hub: whoever assembles a server passes its
routes (``StudyServer(..., console=study.console.add_console_routes)``), so
this package never imports the console. Everything the study decides happens in
:mod:`study.server.session`; this module only moves frames, stamps times,
writes records (in a worker thread, before the messages they precede are
sent) and keeps one live connection per session.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import itertools
import logging
import secrets
import ssl
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any
from typing import Protocol as TypingProtocol

from aiohttp import WSMsgType, web

from study import __version__
from study.client import add_client_routes
from study.protocol import Protocol
from study.server.codec import (
    MAX_FRAME_BYTES,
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
from study.server.controls import ALLOW_TAKEOVER, CONTROL_ACTIONS, ControlAction
from study.server.hosts import binds_every_interface, is_loopback
from study.server.hub import SessionHub
from study.server.records import (
    EndTrial,
    EventRecord,
    FinishSession,
    Record,
    Recorder,
    apply_record,
)
from study.server.session import (
    Received,
    Session,
    SessionState,
    Transition,
    describe,
    transition,
)

log = logging.getLogger("study.server")

HUB_KEY: web.AppKey[SessionHub] = web.AppKey("hub", SessionHub)
NOT_STARTED_REASON = (
    "no session has started yet: the experimenter starts it in the console "
    "(Before the session); connect again in a few seconds"
)
TAKEOVER_APPROVAL_S = 300.0
"""How long an approval waits for the refused device's next hello (protocol section 2)."""


@dataclass(frozen=True)
class TakeoverRequest:
    """A device refused ``device_busy`` while another headset had the session."""

    device_id: str
    connected_device_id: str | None
    t: float


FRAME_QUEUE = 256
"""Frames of one connection read but not yet processed; beyond it reading waits."""


DISK_FULL_REASON = (
    "the recording disk is full; the experimenter frees space and resumes, nothing recorded is lost"
)
"""The ``paused`` reason (``reason_code`` ``disk_full``) while records cannot be written."""


def is_disk_full(error: BaseException) -> bool:
    """Whether a failed write failed for want of space (``ENOSPC``, or a quota)."""
    return isinstance(error, OSError) and error.errno in (errno.ENOSPC, errno.EDQUOT)


@dataclass
class DiskFull:
    """A transition whose records could not all be written for want of space.

    ``written`` records of it are on disk; the rest are written, and its
    messages sent, when the experimenter resumes and there is room.
    """

    result: Transition
    written: int
    error: str
    since: float


@dataclass(frozen=True)
class ServerConfig:
    """Network settings; ``token`` is the pairing token every headset must present."""

    token: str
    host: str = "127.0.0.1"
    port: int = 8765
    heartbeat_s: float = 1.0
    timeout_s: float = 10.0
    max_frame_bytes: int = MAX_FRAME_BYTES
    ssl_context: ssl.SSLContext | None = None
    """TLS for page and socket (``xvr serve --https``): ``https://`` and ``wss://``."""


def new_token() -> str:
    """A fresh pairing token: 16 URL-safe characters, easy to type on a headset."""
    return secrets.token_urlsafe(12)


class ConnectionLog(logging.LoggerAdapter[logging.Logger]):
    """Prefixes every line with the connection id, like websockets' per-connection loggers."""

    def process(self, msg: Any, kwargs: Any) -> tuple[Any, Any]:
        return f"[{self.extra['connection_id']}] {msg}", kwargs  # type: ignore[index]


class SessionRuntime:
    """One participant's live session: the state machine, its recorder and its headset link.

    Parameters
    ----------
    session
        The sans-I/O session (context and state).
    recorder
        Where records go (None: nothing is recorded, for tests and benchmarks).
    hub
        Where console events go.
    clock
        The session clock in seconds (the recorder's, so it runs on across a resume).
    on_finish
        Called once with ``"completed"`` or ``"aborted"`` when the session ends
        (e.g. to update the order ledger).
    """

    def __init__(
        self,
        session: Session,
        *,
        recorder: Recorder | None,
        hub: SessionHub,
        clock: Callable[[], float] | None = None,
        on_finish: Callable[[str], None] | None = None,
    ) -> None:
        self.session = session
        self.recorder = recorder
        self.hub = hub
        self.participant = session.ctx.plan.participant
        origin = time.monotonic()
        self.clock = clock or (lambda: time.monotonic() - origin)
        self.on_finish = on_finish
        self.lock = asyncio.Lock()
        self._link_writes: set[asyncio.Task[None]] = set()
        self.durable_state = session.state
        self.disk_full: DiskFull | None = None
        """Set while the session is held because its records could not be written."""
        """The state as of the last transition whose records are on disk (what ``ack`` may say)."""
        self.connection: web.WebSocketResponse | None = None
        self.connection_id: str | None = None
        self.device_id: str | None = None
        self.finished: str | None = None
        self.completed_trials = 0
        self.step_ms: float | None = None
        self.done_event = asyncio.Event()
        self.participant_source: str | None = None  # e.g. "next in the order ledger"
        self.takeover_request: TakeoverRequest | None = None
        self.takeover_allowed: tuple[str, float] | None = None
        """The device the experimenter allowed to take over, and until when (monotonic s)."""

    @property
    def session_id(self) -> str:
        return self.session.ctx.session_id

    async def begin(self) -> None:
        """Enter the first unfinished plan item (records the trial shown, if any)."""
        async with self.lock:
            await self._commit(self.session.start(self.clock()), send=False)

    def record_link(self, link: Mapping[str, Any], t: float) -> None:
        """Log a headset link or drop (``kind = connection``) behind the writes before it.

        Written under the session's lock like every record, but without holding up the
        handshake (its heartbeats are answered at once); :meth:`links_written` waits for it.
        """
        task = asyncio.create_task(self.record_event("server", "connection", dict(link), t))
        self._link_writes.add(task)
        task.add_done_callback(self._link_writes.discard)

    async def links_written(self) -> None:
        """Return once every link or drop logged so far is written."""
        await asyncio.gather(*self._link_writes)

    async def heartbeat(self, message: Heartbeat) -> None:
        """Answer a heartbeat at once, without the lock: a trial being written does not delay it.

        The answer is computed from :attr:`durable_state`, so its ``ack`` never covers an
        event whose records are still being written.
        """
        t = self.clock()
        await self._announce(transition(self.session.ctx, self.durable_state, Received(message, t)))

    async def receive(self, message: Any, received_at: float) -> Transition:
        async with self.lock:
            if self.disk_full is not None:
                # Held: nothing is applied (the headset keeps its unacknowledged events).
                held = Transition(self.session.state, (self._disk_full_message(),))
                await self._announce(held)
                return held
            before = self.session.state
            result = self.session.receive(message, self.clock())
            await self._commit_or_roll_back(result, before)
            if result.messages and result.messages[0]["type"] == "step":
                self.step_ms = (time.perf_counter() - received_at) * 1e3
            return result

    async def control(self, action: str, reason: str | None, note: str | None) -> dict[str, Any]:
        if action == ALLOW_TAKEOVER:
            return await self.allow_takeover()
        try:
            parsed = ControlAction(action)
        except ValueError:
            return {
                "ok": False,
                "code": "unknown_action",
                "reason": f"unknown action {action!r}; "
                f"use one of {list(CONTROL_ACTIONS)}",
            }
        async with self.lock:
            if self.disk_full is not None:
                if not await self._write_held():
                    return {
                        "ok": False,
                        "code": "disk_full",
                        "reason": f"the recording disk is still full ({self.disk_full.error}); "
                        "free space on it, then resume",
                    }
                if parsed is ControlAction.RESUME and self.session.state.phase.value != "paused":
                    return {"ok": True, "code": None, "reason": None}
            before = self.session.state
            result = self.session.control(parsed, self.clock(), reason=reason, note=note)
            try:
                await self._commit_or_roll_back(result, before)
            except Exception as exc:
                log.exception("%s: control %s failed", self.participant, action)
                return {"ok": False, "code": "internal_error", "reason": f"not applied: {exc}"}
            if self.disk_full is not None and self.disk_full.result is result:
                return {"ok": False, "code": "disk_full", "reason": DISK_FULL_REASON}
        if result.refusal is not None:
            return {"ok": False, "code": result.refusal.code, "reason": result.refusal.reason}
        return {"ok": True, "code": None, "reason": None}

    async def allow_takeover(self) -> dict[str, Any]:
        """The experimenter allows the device last refused ``device_busy`` to take over."""
        request = self.takeover_request
        if request is None:
            return {
                "ok": False,
                "code": "no_takeover_request",
                "reason": "no other headset has asked for this session; nothing to allow",
            }
        self.takeover_allowed = (request.device_id, time.monotonic() + TAKEOVER_APPROVAL_S)
        self.takeover_request = None
        await self.log_takeover(
            "takeover_allowed",
            {"device_id": request.device_id, "connected_device_id": request.connected_device_id},
            f"takeover by headset {request.device_id} allowed in the console: its next "
            f"connection takes the session over from {request.connected_device_id}",
            source="console",
        )
        return {"ok": True, "code": None, "reason": None}

    def admits(self, device_id: str) -> bool:
        """Whether a hello from ``device_id`` may have the session now (protocol section 2).

        Yes when no headset is connected, when it is the connected device, or when the
        experimenter allowed this device's takeover (the approval is used up).
        """
        connected = self.connection is not None and not self.connection.closed
        if not connected or device_id == self.device_id:
            return True
        allowed = self.takeover_allowed
        if allowed is not None and allowed[0] == device_id and time.monotonic() <= allowed[1]:
            self.takeover_allowed = None
            return True
        return False

    async def log_takeover(
        self, kind: str, payload: dict[str, Any], message: str, *, source: str = "server"
    ) -> None:
        """A takeover, its refusal or approval: in the event log and on the console."""
        t = self.clock()
        self.hub.publish({"kind": "takeover", "event": kind, "participant": self.participant,
                          "t": t, **payload})  # fmt: skip
        self.hub.publish({"kind": "log", "participant": self.participant, "t": t,
                          "level": "warning", "message": message})  # fmt: skip
        await self.record_event(source, kind, payload, t)

    async def record_event(self, source: str, kind: str, payload: dict[str, Any], t: float) -> None:
        """One entry in the session's event log (under the lock, off the event loop)."""
        async with self.lock:  # finished is read under it: the session may end while waiting
            if self.recorder is None or self.finished is not None:
                return
            await asyncio.to_thread(self.recorder.log_event, source, kind, payload, t=t)

    async def note_hello(self, hello: Hello, connection_id: str, *, resumed: bool) -> None:
        """Record who connected: the event log's ``hello`` and ``session.json``'s ``headsets``."""
        client = None if hello.client is None else {
            "mode": hello.client.mode, "user_agent": hello.client.user_agent
        }  # fmt: skip
        headset = {
            "device_id": hello.device_id,
            "app_version": hello.app_version,
            "protocol_version": hello.protocol_version,
            "client": client,
        }
        await self.record_event(
            "headset", "hello", {**headset, "connection_id": connection_id, "resumed": resumed},
            self.clock(),
        )  # fmt: skip
        note = getattr(self.recorder, "note_headset", None)
        if note is not None and self.finished is None:
            async with self.lock:
                await asyncio.to_thread(note, headset)

    async def _commit_or_roll_back(self, result: Transition, before: SessionState) -> None:
        """Commit, or if the records cannot be written put the session back where it was.

        The event then counts as not received (its seq too): the headset may send it again,
        and records already written are not written twice (the recorder's keys).
        """
        progress = [0]
        try:
            await self._write(result, progress)
        except Exception as exc:
            self.session.state = before
            if not is_disk_full(exc):
                raise
            await self._hold_for_disk(DiskFull(result, progress[0], str(exc), self.clock()))
            return
        self.durable_state = result.state
        await self._announce(result)

    def _disk_full_message(self) -> dict[str, Any]:
        return {
            "type": "paused",
            "ack": self.durable_state.last_seq,
            "reason": DISK_FULL_REASON,
            "reason_code": "disk_full",
        }

    async def _hold_for_disk(self, held: DiskFull) -> None:
        """Pause for a full disk: the headset is sent ``paused`` (``disk_full``) and the
        console an alert; the transition waits, unacknowledged, for :meth:`_write_held`."""
        self.disk_full = held
        log.error(
            "%s: the recording disk is full (%s); session paused", self.participant, held.error
        )
        where = describe(self.session.ctx, self.session.state)
        alert = (
            f"RECORDING DISK FULL ({held.error}): the session is paused and nothing "
            "acknowledged is lost; free space on the data disk, then press Resume"
        )
        notices = (
            {"kind": "log", "level": "error", "message": alert, "code": "disk_full"},
            {
                **where,
                "kind": "phase",
                "phase": "paused",
                "reason": DISK_FULL_REASON,
                "reason_code": "disk_full",
            },
        )
        await self._announce(
            Transition(self.session.state, (self._disk_full_message(),), notices=notices)
        )

    async def _write_held(self) -> bool:
        """Write the rest of the held transition and send its messages; False if still full."""
        held = self.disk_full
        assert held is not None
        progress = [held.written]
        try:
            await self._write(held.result, progress)
        except Exception as exc:
            held.written = progress[0]
            held.error = str(exc)
            log.error("%s: still cannot write (%s)", self.participant, exc)
            return False
        self.disk_full = None
        self.session.state = self.durable_state = held.result.state
        t = self.clock()
        note = EventRecord(
            "server", "disk_full", {"since": held.since, "until": t, "error": held.error}, t=t
        )
        with contextlib.suppress(Exception):  # the record of the pause itself is best effort
            await self._write(Transition(held.result.state, records=(note,)))
        resumed = {
            "kind": "log",
            "level": "info",
            "message": "recording disk has room again; the session goes on",
        }
        phase = {"kind": "phase", **describe(self.session.ctx, self.session.state)}
        await self._announce(replace(held.result, notices=(*held.result.notices, resumed, phase)))
        return True

    async def _commit(self, result: Transition, *, send: bool = True) -> None:
        """Records first (durable), then console notices, then the headset's messages."""
        await self._write(result)
        self.durable_state = result.state
        await self._announce(result, send=send)

    async def _write(self, result: Transition, progress: list[int] | None = None) -> None:
        """Apply the transition's records in a worker thread, from ``progress[0]`` on;
        ``progress[0]`` counts those written (so a failed write resumes where it stopped)."""
        if result.records:
            if self.recorder is not None and self.finished is None:
                await asyncio.to_thread(self._apply, result.records, progress or [0])
            for record in result.records:
                if isinstance(record, FinishSession):
                    self._finished(record.status)
                elif isinstance(record, EndTrial) and record.outcome["status"] == "completed":
                    self.completed_trials += 1

    def _apply(self, records: Sequence[Record], progress: list[int]) -> None:
        assert self.recorder is not None
        protocol = self.session.ctx.protocol
        for index in range(progress[0], len(records)):
            apply_record(self.recorder, records[index], protocol)
            progress[0] = index + 1

    async def _announce(self, result: Transition, *, send: bool = True) -> None:
        """Notices and messages; a link that breaks now loses nothing (``ready`` resyncs)."""
        t = self.clock()
        for notice in result.notices:
            self.hub.publish({**notice, "participant": self.participant, "t": t})
        connection = self.connection
        if not send or connection is None or connection.closed:
            return
        try:
            for message in result.messages:
                await connection.send_str(encode(message))
        except (ConnectionError, RuntimeError) as exc:
            log.info(
                "%s: link lost while sending (%s); the headset resyncs on reconnect",
                self.participant,
                exc,
            )

    def _finished(self, status: str) -> None:
        if self.finished is None:
            self.finished = status
            self.done_event.set()
            if self.on_finish is not None:
                self.on_finish(status)

    def snapshot(self) -> dict[str, Any]:
        state = self.session.state
        return {
            "participant": self.participant,
            "session_id": self.session_id,
            **describe(self.session.ctx, state),
            "paused_from": state.paused_from.value if state.paused_from else None,
            "consent": state.consent_confirmed,
            "consent_required": self.session.ctx.require_consent,
            "items": len(self.session.ctx.plan.items),
            "last_seq": state.last_seq,
            "connected": self.connection is not None and not self.connection.closed,
            "connection_id": self.connection_id,
            "device_id": self.device_id,
            "completed_trials": self.completed_trials,
            "step_ms": self.step_ms,
            "finished": self.finished,
            "block_order": list(self.session.ctx.plan.block_order),
            "data_path": str(getattr(self.recorder, "folder", "")) or None,
            "participant_source": self.participant_source,
            "takeover_request": None
            if self.takeover_request is None
            else {
                "device_id": self.takeover_request.device_id,
                "connected_device_id": self.takeover_request.connected_device_id,
                "t": self.takeover_request.t,
            },
            "disk_full": self.disk_full is not None,
            **(
                {"phase": "paused", "paused_from": state.phase.value}
                if self.disk_full is not None
                else {}
            ),
        }


def version_problem(protocol_version: str) -> tuple[RefusalCode, str] | None:
    """Why a headset speaking ``protocol_version`` is refused (the version rule), or None."""
    try:
        major, minor, _ = (int(part) for part in protocol_version.split("."))
        own_major, own_minor, _ = (int(part) for part in PROTOCOL_VERSION.split("."))
    except ValueError:
        return (
            RefusalCode.HELLO_REQUIRED,
            f"protocol_version {protocol_version!r} is not semver",
        )
    if major != own_major or minor > own_minor:
        return (
            RefusalCode.VERSION_MISMATCH,
            f"the headset speaks protocol {protocol_version}, "
            f"this server {PROTOCOL_VERSION}; "
            f"install an app for protocol {own_major}.x (x <= {own_minor}) or update the server",
        )
    return None


def check_hello(hello: Hello, *, token: str) -> tuple[RefusalCode, str] | None:
    """Why a ``hello`` is refused (version rule, then token), or None to accept it."""
    problem = version_problem(hello.protocol_version)
    if problem is not None:
        return problem
    if not secrets.compare_digest(hello.token.encode(), token.encode()):
        return RefusalCode.BAD_TOKEN, "the pairing token is wrong; use the token xvr serve printed"
    return None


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


class ConsoleRoutes(TypingProtocol):
    """Mounts a console on the server's app, live from its hub.

    :func:`study.console.add_console_routes` is one; ``token`` is the pairing
    token the console must demand, ``None`` on loopback.
    """

    def __call__(self, app: web.Application, hub: SessionHub, *, token: str | None) -> None: ...


def build_app(
    endpoint: HeadsetEndpoint,
    hub: SessionHub,
    config: ServerConfig,
    console: ConsoleRoutes | None = None,
) -> web.Application:
    """The aiohttp application: ``/ws/headset``, the participant app (``/client/``), the console."""
    app = web.Application()
    app[HUB_KEY] = hub
    app.router.add_get("/ws/headset", endpoint.handle)
    if console is not None:
        # Beyond loopback the console, like the headset, needs the pairing token.
        console(app, hub, token=None if is_loopback(config.host) else config.token)
    add_client_routes(app)
    return app


class StudyServer:
    """A running server: start it, read :attr:`port` and :attr:`token`, stop it.

    >>> # server = StudyServer(runtimes, hub, ServerConfig(token=new_token(), port=0))
    >>> # port = await server.start(); ...; await server.stop()
    """

    def __init__(
        self,
        runtimes: Sequence[SessionRuntime],
        hub: SessionHub,
        config: ServerConfig,
        *,
        protocol: Protocol | None = None,
        sessions_from_console: bool = False,
        console: ConsoleRoutes | None = None,
    ) -> None:
        if protocol is None:
            if not runtimes:
                raise ValueError("a server started without sessions needs the study protocol")
            protocol = runtimes[0].session.ctx.protocol
        self.runtimes = list(runtimes)
        self.hub = hub
        self.config = config
        codec = Codec(
            rays=protocol.lidar.rays,
            range_m=protocol.lidar.range_m,
            max_frame_bytes=config.max_frame_bytes,
        )
        self.endpoint = HeadsetEndpoint(
            self.runtimes, config, codec, hub, sessions_from_console=sessions_from_console
        )
        self.app = build_app(self.endpoint, hub, config, console)
        self._runner: web.AppRunner | None = None
        self.port: int | None = None
        self._session_added = asyncio.Event()
        if self.runtimes:
            self._session_added.set()
        self.on_stop: list[Callable[[], None]] = []
        """Called once the server has stopped (e.g. to free the study's lock)."""

    @property
    def token(self) -> str:
        return self.config.token

    @property
    def url(self) -> str:
        """The headset socket's URL on the bound address (127.0.0.1 when bound to all)."""
        host = "127.0.0.1" if binds_every_interface(self.config.host) else self.config.host
        return self.url_for(host)

    def origin_for(self, host: str) -> str:
        """``http://HOST:PORT`` (``https`` with TLS): the page's and console's origin."""
        scheme = "http" if self.config.ssl_context is None else "https"
        return f"{scheme}://{host}:{self.port}"

    def url_for(self, host: str) -> str:
        """The headset socket (``ws://`` or ``wss://``) reached through ``host``."""
        return self.origin_for(host).replace("http", "ws", 1) + "/ws/headset"

    async def start(self) -> int:
        """Enter every session's first item, bind, and return the bound port (``port=0``: any)."""
        for runtime in self.runtimes:
            await runtime.begin()
        self._runner = web.AppRunner(self.app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(
            self._runner, self.config.host, self.config.port, ssl_context=self.config.ssl_context
        )
        await site.start()
        self.port = int(self._runner.addresses[0][1])
        self.hub.server_info.update(
            host=self.config.host, port=self.port, url=self.url, pairing_token=self.config.token
        )  # the console shows the token the experimenter types into the headset
        log.info("serving %d session(s) on %s", len(self.runtimes), self.url)
        return self.port

    async def add_session(self, runtime: SessionRuntime) -> None:
        """Serve one more session now: enter its first item and let headsets pick it."""
        await runtime.begin()
        self.runtimes.append(runtime)
        self.endpoint.add(runtime)
        self._session_added.set()

    def running(self) -> SessionRuntime | None:
        """The session that has not finished yet, if any."""
        return next((r for r in self.runtimes if r.finished is None), None)

    async def wait_done(self) -> None:
        """Return once a session exists and every session has finished (completed or aborted)."""
        await self._session_added.wait()
        while (runtime := self.running()) is not None:
            await runtime.done_event.wait()

    async def stop(self) -> None:
        """Close every connection (1001), stop listening, close unfinished recorders.

        A closed (not finished) recorder leaves its session resumable.
        """
        for runtime in self.runtimes:
            if runtime.connection is not None and not runtime.connection.closed:
                await runtime.connection.close(code=1001, message=b"server shutting down")
            await runtime.links_written()
            async with runtime.lock:
                if runtime.recorder is not None and runtime.finished is None:
                    await asyncio.to_thread(runtime.recorder.close)
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None
        while self.on_stop:
            self.on_stop.pop()()
