"""The thin asyncio server: aiohttp WebSockets around the sans-I/O codec and session.

``/ws/headset`` speaks ``protocols/headset-protocol.md``. The experimenter
console is a view on the server's hub and the participant's page a set of
static files: whoever assembles a server passes their routes
(``StudyServer(..., console=study.console.add_console_routes,
client=study.client.add_client_routes)``, as ``xvr serve`` does in
:mod:`study.serve_cli`), so this package imports neither. Everything the study decides happens in
:mod:`study.sansio.session`; this module assembles the aiohttp application
and runs it (:class:`StudyServer`); the live session is
:mod:`study.server.runtime`, the socket handler :mod:`study.server.endpoint`,
the handshake rules :mod:`study.sansio.handshake`.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Sequence
from typing import Protocol as TypingProtocol

from aiohttp import web

from study.protocol import Protocol
from study.sansio.codec import Codec
from study.sansio.handshake import ServerConfig
from study.server import edge
from study.server.endpoint import HeadsetEndpoint
from study.server.hosts import binds_every_interface, local_names
from study.server.hub import SessionHub
from study.server.runtime import SessionRuntime

log = logging.getLogger("study.server")


HUB_KEY: web.AppKey[SessionHub] = web.AppKey("hub", SessionHub)


class ConsoleRoutes(TypingProtocol):
    """Mounts a console on the server's app, live from its hub.

    :func:`study.console.add_console_routes` is one; ``token`` is the console
    token every console must present (:attr:`ServerConfig.console_token`).
    """

    def __call__(self, app: web.Application, hub: SessionHub, *, token: str) -> None: ...


PageRoutes = Callable[[web.Application], None]
"""Mounts a page on the server's app: :func:`study.client.add_client_routes` (``/client/``)."""


def build_app(
    endpoint: HeadsetEndpoint,
    hub: SessionHub,
    config: ServerConfig,
    console: ConsoleRoutes | None = None,
    client: PageRoutes | None = None,
) -> web.Application:
    """The aiohttp application: ``/ws/headset``, and the console and participant page given.

    Every request's ``Host`` must name this server (:mod:`study.server.edge`).
    """
    checked = edge.host_check(
        (*local_names(config.host), *config.allowed_hosts),
        every_interface=binds_every_interface(config.host),
    )
    app = web.Application(middlewares=[checked])
    app[HUB_KEY] = hub
    app[edge.GUARD_KEY] = edge.ConnectionGuard()
    app.router.add_get("/ws/headset", endpoint.handle)
    if console is not None:
        console(app, hub, token=config.console_token)
    if client is not None:
        client(app)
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
        client: PageRoutes | None = None,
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
        self.app = build_app(self.endpoint, hub, config, console, client)
        self._runner: web.AppRunner | None = None
        self.port: int | None = None
        self._session_added = asyncio.Event()
        if self.runtimes:
            self._session_added.set()
        self._undo_quiet_accept: Callable[[], None] | None = None
        self.on_stop: list[Callable[[], None]] = []
        """Called once the server has stopped (e.g. to free the study's lock)."""

    @property
    def token(self) -> str:
        return self.config.token

    @property
    def console_token(self) -> str:
        return self.config.console_token

    def console_url(self, host: str) -> str:
        """The console page reached through ``host``, with the console token (a cookie after)."""
        return f"{self.origin_for(host)}/?token={self.config.console_token}"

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
        self._runner = edge.GuardedRunner(
            self.app,
            access_log=None,
            handle_signals=False,
            keepalive_timeout=edge.REQUEST_HEAD_S,  # no request head in time: closed
            logger=edge.RequestLog(logging.getLogger("aiohttp.server")),
        )
        await self._runner.setup()
        site = edge.GuardedSite(
            self._runner,
            self.config.host,
            self.config.port,
            ssl_context=self.config.ssl_context,
            backlog=edge.BACKLOG,
        )
        self._undo_quiet_accept = edge.quiet_accept_failures(asyncio.get_running_loop())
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
        if self._runner is not None:
            # every handler ends here, logging its drop: the recorders stay open for it
            await self._runner.cleanup()
            self._runner = None
        for runtime in self.runtimes:
            await runtime.links_written()
            async with runtime.lock:
                if runtime.recorder is not None and runtime.finished is None:
                    await asyncio.to_thread(runtime.recorder.close)
        if self._undo_quiet_accept is not None:
            self._undo_quiet_accept()
            self._undo_quiet_accept = None
        while self.on_stop:
            self.on_stop.pop()()
