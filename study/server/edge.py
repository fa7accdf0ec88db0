"""The server's network edge: whom it answers, and what a silent socket may cost.

- **Host check** (DNS rebinding): every request's ``Host`` must name this
  server (:func:`study.server.hosts.host_allowed`), else 403 and a log line.
- **Deadlines**: a connection that has not sent a whole request head within
  :data:`REQUEST_HEAD_S` of opening (or of its last answer) is closed, one
  byte every 2 s or none at all; so is a TLS handshake that takes longer.
- **Caps**: a connection is *unsettled* until its handler accepts it (a
  headset's ``hello``, a console's token): at most :data:`UNSETTLED_PER_PEER`
  per peer address and :data:`UNSETTLED_TOTAL` in all. A new connection over a
  cap closes the oldest unsettled one, so a newcomer always gets its turn
  (:class:`UnsettledConnections`, pure).
- **File limit**: :func:`raise_file_limit` lifts the soft open-file limit to
  the hard one at start.
- **Quiet log**: running out of files at ``accept()`` is logged once a minute,
  not per attempt; a malformed request is one line (no traceback), at most
  :data:`MALFORMED_LINES_PER_MINUTE` a minute (:class:`LogBudget`).
"""

from __future__ import annotations

import asyncio
import logging
import math
import resource
import time
from collections import OrderedDict
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from aiohttp import hdrs, web
from aiohttp.http_exceptions import HttpProcessingError
from aiohttp.web_protocol import RequestHandler

from study.server.hosts import host_allowed, host_name

log = logging.getLogger("study.server")

REQUEST_HEAD_S = 5.0
"""A connection's TLS handshake, and each request head, must arrive within this."""
UNSETTLED_PER_PEER = 32
"""Connections one address may hold before a handler accepts them (a browser opens about 6)."""
UNSETTLED_TOTAL = 256
"""Connections all addresses together may hold before a handler accepts them."""
WANTED_FILE_LIMIT = 65536
"""The soft open-file limit :func:`raise_file_limit` asks for (at most the hard limit)."""
BACKLOG = 1024
"""The listening socket's accept queue (the kernel caps it at ``net.core.somaxconn``)."""
MALFORMED_LINES_PER_MINUTE = 20
ACCEPT_FAILURE = "socket.accept() out of system resource"
"""asyncio's message (to the loop's exception handler) when ``accept()`` fails for want of files."""

K = TypeVar("K")


@dataclass
class LogBudget:
    """At most ``per_minute`` lines a minute; :meth:`take` says how many were held back."""

    per_minute: int
    clock: Callable[[], float] = time.monotonic
    _window: float = -math.inf
    _used: int = 0
    _held: int = 0

    def take(self) -> int | None:
        """``None``: stay silent; else log now, saying how many lines were held back before.

        >>> now = [0.0]
        >>> budget = LogBudget(1, clock=lambda: now[0])
        >>> budget.take(), budget.take(), budget.take()
        (0, None, None)
        >>> now[0] = 60.0
        >>> budget.take()
        2
        """
        now = self.clock()
        held = 0
        if now - self._window >= 60.0:
            held, self._window, self._used, self._held = self._held, now, 0, 0
        if self._used < self.per_minute:
            self._used += 1
            return held
        self._held += 1
        return None


@dataclass
class UnsettledConnections(Generic[K]):
    """Connections no handler has accepted yet, by peer, oldest first. Pure bookkeeping.

    >>> pending = UnsettledConnections[str](per_peer=2, total=3)
    >>> [pending.open(key, "10.0.0.1") for key in ("a1", "a2", "a3")]
    [[], [], ['a1']]
    >>> pending.open("b1", "10.0.0.2"), pending.open("c1", "10.0.0.3")
    ([], ['a2'])
    """

    per_peer: int = UNSETTLED_PER_PEER
    total: int = UNSETTLED_TOTAL
    _peers: dict[K, str] = field(default_factory=dict)
    _by_peer: dict[str, OrderedDict[K, None]] = field(default_factory=dict)

    def open(self, key: K, peer: str) -> list[K]:
        """Count a new connection; return the older ones to close to stay within the caps."""
        self._peers[key] = peer
        self._by_peer.setdefault(peer, OrderedDict())[key] = None
        victims = []
        while len(self._by_peer[peer]) > self.per_peer:
            victims.append(self._oldest(self._by_peer[peer]))
        while len(self._peers) > self.total:
            victims.append(self._oldest(self._peers))
        return victims

    def _oldest(self, keys: Iterable[K]) -> K:
        victim = next(iter(keys))
        self.settle(victim)
        return victim

    def settle(self, key: K) -> None:
        """The connection was accepted by its handler, or closed: it counts no more."""
        peer = self._peers.pop(key, None)
        if peer is None:
            return
        keys = self._by_peer[peer]
        keys.pop(key, None)
        if not keys:
            del self._by_peer[peer]

    def __len__(self) -> int:
        return len(self._peers)

    def of_peer(self, peer: str) -> int:
        return len(self._by_peer.get(peer, ()))


class ConnectionGuard:
    """Applies :class:`UnsettledConnections` to an aiohttp server's connections."""

    def __init__(self, per_peer: int = UNSETTLED_PER_PEER, total: int = UNSETTLED_TOTAL) -> None:
        self.unsettled = UnsettledConnections[RequestHandler](per_peer, total)
        self.closed = 0
        """Connections closed to stay within the caps, since start."""
        self._budget = LogBudget(1)

    def attach(self, server: web.Server) -> None:
        """Watch every connection the server makes (aiohttp tells its manager of each)."""
        made, lost = server.connection_made, server.connection_lost

        def connection_made(handler: RequestHandler, transport: asyncio.Transport) -> None:
            made(handler, transport)
            peer = transport.get_extra_info("peername")
            victims = self.unsettled.open(handler, str(peer[0]) if peer else "?")
            for victim in victims:
                victim.force_close()
            if victims:
                self.closed += len(victims)
                held = self._budget.take()
                if held is not None:
                    log.warning(
                        "closed %d connection(s) that sent nothing useful, to keep room for "
                        "new ones (at most %d per address, %d in all, before a headset's hello "
                        "or a console's token); %d closed since start",
                        len(victims), self.unsettled.per_peer, self.unsettled.total, self.closed,
                    )  # fmt: skip

        def connection_lost(handler: RequestHandler, exc: BaseException | None = None) -> None:
            self.unsettled.settle(handler)
            lost(handler, exc)

        server.connection_made = connection_made  # type: ignore[method-assign]
        server.connection_lost = connection_lost  # type: ignore[method-assign]


GUARD_KEY: web.AppKey[ConnectionGuard] = web.AppKey("connection_guard", ConnectionGuard)


def settle(request: web.Request) -> None:
    """The handler accepted this connection (a headset's hello, a console's token): uncap it."""
    guard = request.app.get(GUARD_KEY)
    if guard is not None and isinstance(request.protocol, RequestHandler):
        guard.unsettled.settle(request.protocol)


class GuardedRunner(web.AppRunner):
    """An :class:`aiohttp.web.AppRunner` whose server's connections the app's guard watches."""

    async def _make_server(self) -> web.Server:
        server = await super()._make_server()
        self.app[GUARD_KEY].attach(server)
        return server


class GuardedSite(web.TCPSite):
    """A TCP site whose TLS handshakes must finish within :data:`REQUEST_HEAD_S`."""

    async def start(self) -> None:
        await web.BaseSite.start(self)  # registers the site with its runner
        assert self._runner.server is not None
        self._server = await asyncio.get_running_loop().create_server(
            self._runner.server,
            self._host,
            self._port,
            ssl=self._ssl_context,
            backlog=self._backlog,
            ssl_handshake_timeout=REQUEST_HEAD_S if self._ssl_context is not None else None,
        )
        self._bound_port = int(self._server.sockets[0].getsockname()[1])


def host_check(names: Iterable[str], *, every_interface: bool) -> Any:
    """Middleware answering 403 to a request whose ``Host`` is not a name of this server."""
    allowed = tuple(names)
    budget = LogBudget(MALFORMED_LINES_PER_MINUTE)
    shown = ", ".join(allowed)

    @web.middleware
    async def check_host(
        request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
    ) -> web.StreamResponse:
        host = request.headers.get(hdrs.HOST)
        if host_allowed(host, allowed, every_interface=every_interface):
            return await handler(request)
        if budget.take() is not None:
            log.warning(
                "refused a request from %s for Host %r: not a name of this server "
                "(a page of another site reached it by DNS rebinding, or the address is not "
                "one it was started for); open it at one of: %s",
                request.remote, host, shown,
            )  # fmt: skip
        raise web.HTTPForbidden(
            text=f"this server does not answer to the name {host_name(host or '')!r}; "
            f"open it at one of: {shown} (or restart xvr serve with --host NAME)\n"
        )

    return check_host


class RequestLog(logging.LoggerAdapter[logging.Logger]):
    """aiohttp's per-connection logger: a malformed request is one line, not a traceback."""

    def __init__(self, logger: logging.Logger) -> None:
        super().__init__(logger, {})
        self.budget = LogBudget(MALFORMED_LINES_PER_MINUTE)

    def log(self, level: int, msg: object, *args: object, **kwargs: Any) -> None:
        error = kwargs.get("exc_info")
        if not isinstance(error, HttpProcessingError):
            super().log(level, msg, *args, **kwargs)
            return
        held = self.budget.take()
        if held is not None:
            remote = args[0] if args else "?"
            more = f" ({held} more in the last minute, not shown)" if held else ""
            self.logger.warning(
                "malformed HTTP request from %s: %s; answered %s and closed%s",
                remote, (error.message or type(error).__name__).strip(), error.code, more,
            )  # fmt: skip


def quiet_accept_failures(loop: asyncio.AbstractEventLoop) -> Callable[[], None]:
    """Log ``accept()`` failing for want of files once a minute; returns the undo.

    asyncio reports each failed ``accept()`` (then waits a second and tries
    again) to the loop's exception handler, with a traceback; other reports go
    where they went before.
    """
    previous = loop.get_exception_handler()
    budget = LogBudget(1)

    def handle(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        if context.get("message") != ACCEPT_FAILURE:
            if previous is not None:
                previous(loop, context)
            else:
                loop.default_exception_handler(context)
            return
        held = budget.take()
        if held is not None:
            log.error(
                "out of open files: new connections wait (%s)%s; raise the limit "
                "(ulimit -n) or find what holds the connections open",
                context.get("exception"),
                f"; {held} more such failures in the last minute" if held else "",
            )

    loop.set_exception_handler(handle)
    return lambda: loop.set_exception_handler(previous)


@dataclass(frozen=True)
class FileLimit:
    """The soft open-file limit before and after :func:`raise_file_limit`, and the hard one."""

    before: int
    after: int
    hard: int


def raise_file_limit(
    wanted: int = WANTED_FILE_LIMIT,
    *,
    get: Callable[[int], tuple[int, int]] = resource.getrlimit,
    set_: Callable[[int, tuple[int, int]], None] = resource.setrlimit,
) -> FileLimit:
    """Lift the soft ``RLIMIT_NOFILE`` towards ``wanted``, as far as the hard limit allows."""
    soft, hard = get(resource.RLIMIT_NOFILE)
    ceiling = wanted if hard == resource.RLIM_INFINITY else min(wanted, hard)
    if soft != resource.RLIM_INFINITY and soft < ceiling:
        try:
            set_(resource.RLIMIT_NOFILE, (ceiling, hard))
        except (OSError, ValueError):
            return FileLimit(soft, soft, hard)
        return FileLimit(soft, ceiling, hard)
    return FileLimit(soft, soft, hard)
