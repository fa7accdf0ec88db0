"""The participant app: a WebXR page for the Quest 3 Browser, served by ``xvr serve``.

Static files only (HTML, ES modules, CSS, vendored three.js and the Inter font
in ``static/``, no build step); the page talks to ``/ws/headset`` on its own
origin (see docs/participant-client.md). :func:`add_client_routes` mounts it at
:data:`CLIENT_PATH`.

Caching: each folder of ``static/vendor/`` is served under a name holding a hash of
its content (``/client/vendor/three-<hash>/three.module.js``), cached for a year and
never revalidated, and sent gzip-compressed from the ``.gz`` file beside each
script; the page rewrites its references to those names when it is served. The
page, the app's own modules and its style are revalidated on every load (a 304 when
unchanged), so a headset never runs a stale mix of modules; the modules and the style
are gzip-compressed as they are served (once per file version, kept in memory).
"""

from __future__ import annotations

import gzip
import hashlib
from collections.abc import Mapping
from pathlib import Path

from aiohttp import web

from study.shipped import package_file

STATIC_DIR = package_file(__name__, "static")
"""The page's files: ``index.html``, the JavaScript modules, CSS and ``vendor/``."""

CLIENT_PATH = "/client/"
"""Where ``xvr serve`` serves the page; the headset opens ``CLIENT_PATH?token=T``."""

IMMUTABLE = "public, max-age=31536000, immutable"
"""The cache lifetime of a content-hashed vendored file: a year, never revalidated."""

COMPRESSED_SUFFIX = ".gz"
"""The precompressed copy beside a vendored script (aiohttp sends it to a gzip client)."""

_VENDOR = "vendor/"
_APP_TYPES = {".js": "text/javascript", ".css": "text/css"}


def vendor_digest(folder: Path) -> str:
    """A short content hash of a vendored folder: every file's relative name and bytes."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        if path.suffix == COMPRESSED_SUFFIX:
            continue  # the compressed copies follow from the files
        digest.update(path.relative_to(folder).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:12]


def vendor_names(static_dir: Path) -> dict[str, str]:
    """Each vendored folder's name -> its content-hashed name (``three`` -> ``three-1a2b...``)."""
    vendor = static_dir / "vendor"
    return {
        folder.name: f"{folder.name}-{vendor_digest(folder)}"
        for folder in sorted(vendor.iterdir())
        if folder.is_dir()
    }


def hashed_page(html: str, names: Mapping[str, str]) -> str:
    """The page with every reference to a vendored folder pointing at its hashed name."""
    for plain, hashed in names.items():
        html = html.replace(f"{CLIENT_PATH}{_VENDOR}{plain}/", f"{CLIENT_PATH}{_VENDOR}{hashed}/")
    return html


def add_client_routes(app: web.Application, static_dir: Path = STATIC_DIR) -> None:
    """Serve the participant app at :data:`CLIENT_PATH` (same origin as ``/ws/headset``)."""
    names = vendor_names(static_dir)
    folders = {hashed: static_dir / "vendor" / plain for plain, hashed in names.items()}
    plain_folders = {plain: static_dir / "vendor" / plain for plain in names}

    async def index(request: web.Request) -> web.Response:
        body = hashed_page((static_dir / "index.html").read_text(encoding="utf-8"), names)
        etag = hashlib.sha256(body.encode()).hexdigest()[:16]
        headers = {"Cache-Control": "no-cache", "ETag": f'"{etag}"'}
        if request.headers.get("If-None-Match") == f'"{etag}"':
            return web.Response(status=304, headers=headers)
        return web.Response(text=body, content_type="text/html", headers=headers)

    async def vendored(request: web.Request) -> web.FileResponse:
        # a hashed name is cached for good; a plain one (vendor/three/...) is revalidated
        hashed = folders.get(request.match_info["folder"])
        folder = hashed or plain_folders.get(request.match_info["folder"])
        path = None if folder is None else folder / request.match_info["name"]
        if path is None or path.suffix == COMPRESSED_SUFFIX or not _inside(path, folder):
            raise web.HTTPNotFound(text="not a vendored file of this version: reload the page")
        # FileResponse sends the .gz beside the file when the client accepts gzip
        return web.FileResponse(path, headers={"Cache-Control": IMMUTABLE} if hashed else None)

    app.router.add_get(CLIENT_PATH.rstrip("/"), _redirect)
    app.router.add_get(CLIENT_PATH, index)
    app.router.add_get(f"{CLIENT_PATH}{_VENDOR}{{folder}}/{{name}}", vendored)
    app.router.add_get(CLIENT_PATH + "{name:(js/.+|client\\.css)}", _AppFiles(static_dir).handle)
    app.router.add_static(CLIENT_PATH, static_dir, append_version=False)
    app.on_response_prepare.append(_no_cache)


class _AppFiles:
    """The app's own modules and style: revalidated (ETag, 304) and gzip-compressed for a
    client that accepts it, each file version compressed once."""

    def __init__(self, static_dir: Path) -> None:
        self.static_dir = static_dir.resolve()
        self.cache: dict[Path, tuple[int, int, str, bytes, bytes]] = {}

    async def handle(self, request: web.Request) -> web.Response:
        path = (self.static_dir / request.match_info["name"]).resolve()
        if (
            not path.is_relative_to(self.static_dir)
            or path.suffix not in _APP_TYPES
            or not path.is_file()
        ):
            raise web.HTTPNotFound()
        stat = path.stat()
        cached = self.cache.get(path)
        if cached is None or cached[:2] != (stat.st_mtime_ns, stat.st_size):
            data = path.read_bytes()
            etag = f'"{hashlib.sha256(data).hexdigest()[:16]}"'
            cached = (stat.st_mtime_ns, stat.st_size, etag, data, gzip.compress(data, 6, mtime=0))
            self.cache[path] = cached
        etag, data, packed = cached[2:]
        headers = {"Cache-Control": "no-cache", "ETag": etag, "Vary": "Accept-Encoding"}
        if request.headers.get("If-None-Match") == etag:
            return web.Response(status=304, headers=headers)
        if "gzip" in request.headers.get("Accept-Encoding", ""):
            headers["Content-Encoding"] = "gzip"
            data = packed
        return web.Response(
            body=data, content_type=_APP_TYPES[path.suffix], charset="utf-8", headers=headers
        )


def _inside(path: Path, folder: Path | None) -> bool:
    return folder is not None and path.is_file() and path.resolve().parent == folder.resolve()


async def _redirect(request: web.Request) -> web.Response:
    raise web.HTTPFound(CLIENT_PATH + (f"?{request.query_string}" if request.query_string else ""))


async def _no_cache(request: web.Request, response: web.StreamResponse) -> None:
    # Everything but the hashed vendored files (their handler says IMMUTABLE): revalidate
    # every load (ETag/Last-Modified make that a 304).
    if request.path.startswith(CLIENT_PATH):
        response.headers.setdefault("Cache-Control", "no-cache")


__all__ = [
    "CLIENT_PATH",
    "IMMUTABLE",
    "STATIC_DIR",
    "add_client_routes",
    "hashed_page",
    "vendor_digest",
    "vendor_names",
]
