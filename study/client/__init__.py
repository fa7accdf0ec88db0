"""The participant app: a WebXR page for the Quest 3 Browser, served by ``xvr serve``.

Static files only (HTML, ES modules, CSS, vendored three.js and the Inter font
in ``static/``, no build step); the page talks to ``/ws/headset`` on its own
origin (see docs/participant-client.md). :func:`add_client_routes` mounts it at
:data:`CLIENT_PATH`.
"""

from __future__ import annotations

from aiohttp import web

from study.shipped import package_file

STATIC_DIR = package_file(__name__, "static")
"""The page's files: ``index.html``, the JavaScript modules, CSS and ``vendor/``."""

CLIENT_PATH = "/client/"
"""Where ``xvr serve`` serves the page; the headset opens ``CLIENT_PATH?token=T``."""


async def _index(request: web.Request) -> web.FileResponse:
    return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})


async def _redirect(request: web.Request) -> web.Response:
    raise web.HTTPFound(CLIENT_PATH + (f"?{request.query_string}" if request.query_string else ""))


async def _no_cache(request: web.Request, response: web.StreamResponse) -> None:
    # The page and its modules change with the installed version: revalidate every load
    # (ETag/Last-Modified make that a 304), so a headset never runs a stale mix of modules.
    if request.path.startswith(CLIENT_PATH):
        response.headers.setdefault("Cache-Control", "no-cache")


def add_client_routes(app: web.Application) -> None:
    """Serve the participant app at :data:`CLIENT_PATH` (same origin as ``/ws/headset``)."""
    app.router.add_get(CLIENT_PATH.rstrip("/"), _redirect)
    app.router.add_get(CLIENT_PATH, _index)
    app.router.add_static(CLIENT_PATH, STATIC_DIR, append_version=False)
    app.on_response_prepare.append(_no_cache)


__all__ = ["CLIENT_PATH", "STATIC_DIR", "add_client_routes"]
