"""The console's aiohttp routes: the page at ``/``, its files under ``/console/``, ``/ws/console``.

The socket handler is a thin adapter: it subscribes to the session hub, sends
the hub's snapshot and then every event (prepared by
:func:`study.console.messages.console_event`), and turns the console's control
frames into ``await hub.control(...)`` calls. A console that disconnects only
ends its own subscription; the headset and the other consoles go on.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import logging
from pathlib import Path
from typing import Any, Protocol

from aiohttp import WSMsgType, web

from study.console.messages import (
    UNAUTHORIZED_CLOSE_CODE,
    ControlRequest,
    console_event,
    control_reply,
    hub_call,
    is_loopback,
    json_safe,
    parse_control,
    same_origin,
    token_matches,
)
from study.errors import StudyError

STATIC_DIR = Path(__file__).resolve().parent / "static"
"""The page's HTML, CSS and JavaScript, shipped in the package (no build step)."""

CONSOLE_SOCKET_PATH = "/ws/console"
log = logging.getLogger("study.console")
_console_ids = itertools.count(1)


class ConsoleHub(Protocol):
    """What the console needs of the server's session hub."""

    def subscribe(self) -> asyncio.Queue[dict[str, Any]]: ...

    async def control(
        self, action: str, reason: str | None = None, note: str | None = None
    ) -> Any: ...

    def snapshot(self) -> dict[str, Any]: ...


def add_console_routes(app: web.Application, hub: ConsoleHub, *, token: str | None = None) -> None:
    """Serve the experimenter console from ``app``, live from ``hub``.

    Parameters
    ----------
    app
        The server's aiohttp application (the headset's socket lives beside it).
    hub
        The session hub; if it has ``unsubscribe(queue)``, a closing console calls it.
    token
        The pairing token when the server is bound beyond loopback; a console
        must then present it (``?token=`` on the page or the socket). ``None``
        means no token, which the console accepts only on a loopback socket.
    """
    handler = _ConsoleSocket(hub, token)
    app.router.add_get("/", _index)
    app.router.add_get(CONSOLE_SOCKET_PATH, handler.handle)
    app.router.add_static("/console/", STATIC_DIR, append_version=False)


async def _index(request: web.Request) -> web.FileResponse:
    # The page holds no session data (that arrives over the token-checked socket).
    return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})


class _ConsoleSocket:
    """One handler shared by every console connection."""

    def __init__(self, hub: ConsoleHub, token: str | None) -> None:
        self.hub = hub
        self.token = token

    async def handle(self, request: web.Request) -> web.StreamResponse:
        console_id = next(_console_ids)
        if not same_origin(request.headers.get("Origin"), request.host):
            log.warning(
                "console %d: refused a page from origin %s", console_id, request.headers["Origin"]
            )
            raise web.HTTPForbidden(text="the console only accepts pages this server served")
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=64 * 1024)
        await ws.prepare(request)
        refusal = self._refusal(request)
        if refusal is not None:
            log.warning("console %d: refused: %s", console_id, refusal)
            await ws.close(code=UNAUTHORIZED_CLOSE_CODE, message=refusal.encode()[:120])
            return ws
        log.info("console %d: connected from %s", console_id, request.remote)
        queue = self.hub.subscribe()
        sender = asyncio.create_task(self._send_events(ws, queue, console_id))
        try:
            await _send(ws, {**self.hub.snapshot(), "kind": "snapshot"})
            async for message in ws:
                if message.type == WSMsgType.TEXT:
                    await _send(ws, await self._apply(message.data, console_id))
                elif message.type == WSMsgType.ERROR:
                    break
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender
            unsubscribe = getattr(self.hub, "unsubscribe", None)
            if unsubscribe is not None:
                unsubscribe(queue)
            log.info("console %d: disconnected", console_id)
        return ws

    def _refusal(self, request: web.Request) -> str | None:
        """Why this connection may see nothing, or ``None`` when it may."""
        if self.token is None:
            local = request.transport.get_extra_info("sockname") if request.transport else None
            if local is None or is_loopback(str(local[0])):
                return None
            return "this server has no token but is bound beyond loopback; restart it with a token"
        if token_matches(self.token, request.query.get("token")):
            return None
        return "wrong or missing token"

    async def _apply(self, text: str, console_id: int) -> dict[str, Any]:
        request: ControlRequest | None = None
        try:
            request = parse_control(text)
            action, reason, note = hub_call(request)
            await self.hub.control(action, reason=reason, note=note)
        except StudyError as exc:
            log.info("console %d: control refused: %s", console_id, exc)
            return control_reply(request, ok=False, error=str(exc))
        except Exception:
            # A bug in the hub must not cost the experimenter their console.
            log.exception("console %d: control failed", console_id)
            return control_reply(
                request, ok=False, error="the server failed on this control; see its log"
            )
        log.info("console %d: %s applied", console_id, request.action)
        return control_reply(request, ok=True)

    async def _send_events(
        self, ws: web.WebSocketResponse, queue: asyncio.Queue[dict[str, Any]], console_id: int
    ) -> None:
        while not ws.closed:
            event = await queue.get()
            try:
                await _send(ws, console_event(event))
            except ConnectionError:
                log.info("console %d: gone while sending", console_id)
                return


async def _send(ws: web.WebSocketResponse, frame: dict[str, Any]) -> None:
    await ws.send_str(json.dumps(json_safe(frame), allow_nan=False, separators=(",", ":")))
