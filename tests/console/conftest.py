"""Fixtures for the console tests: a console server in a thread, and headless Chromium.

The browser is Debian's ``/usr/bin/chromium`` driven by Playwright's Python
package (no browser download). Without it the browser tests skip and say what
to install.
"""

from __future__ import annotations

import asyncio
import shutil
import threading
from collections.abc import Callable, Coroutine, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pytest
from aiohttp import web

from study.console import add_console_routes
from tests.console.fake_hub import FakeHub

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
T = TypeVar("T")


@dataclass
class ThreadedServer:
    """An aiohttp app serving on 127.0.0.1 from its own event loop in a thread."""

    loop: asyncio.AbstractEventLoop
    url: str

    def call(self, coroutine: Coroutine[Any, Any, T], timeout: float = 10.0) -> T:
        """Run ``coroutine`` on the server's loop and wait for its result."""
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(timeout)

    def call_soon(self, function: Callable[[], Any]) -> None:
        self.loop.call_soon_threadsafe(function)


def serve_in_thread(make_app: Callable[[], web.Application]) -> Iterator[ThreadedServer]:
    """Serve ``make_app()`` (built on the server thread's loop) until the generator closes."""
    loop = asyncio.new_event_loop()
    ready = threading.Event()
    holder: dict[str, Any] = {}

    async def start() -> None:
        runner = web.AppRunner(make_app())
        await runner.setup()
        site = web.TCPSite(runner, "127.0.0.1", 0)
        await site.start()
        holder["runner"] = runner
        holder["port"] = runner.addresses[0][1]

    def run() -> None:
        asyncio.set_event_loop(loop)
        loop.run_until_complete(start())
        ready.set()
        loop.run_forever()

    thread = threading.Thread(target=run, name="console-test-server", daemon=True)
    thread.start()
    assert ready.wait(10), "the console test server did not start"
    server = ThreadedServer(loop, f"http://127.0.0.1:{holder['port']}")
    try:
        yield server
    finally:
        server.call(holder["runner"].cleanup())
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)
        loop.close()


@dataclass
class ConsoleServer:
    """A console served from a :class:`FakeHub`."""

    server: ThreadedServer
    hub: FakeHub
    token: str | None

    @property
    def url(self) -> str:
        return self.server.url

    def page_url(self, token: str | None = None) -> str:
        return f"{self.url}/" + (f"?token={token}" if token else "")


def start_console_server(token: str | None = None) -> Iterator[ConsoleServer]:
    hub = FakeHub()

    def make_app() -> web.Application:
        app = web.Application()
        add_console_routes(app, hub, token=token)
        return app

    for server in serve_in_thread(make_app):
        yield ConsoleServer(server, hub, token)


@pytest.fixture
def console_server() -> Iterator[ConsoleServer]:
    """A loopback console (no token) over a fresh FakeHub."""
    yield from start_console_server()


@pytest.fixture
def guarded_console_server() -> Iterator[ConsoleServer]:
    """A console that demands a token, as when ``xvr serve`` is bound beyond loopback."""
    yield from start_console_server(token="s3cret-pairing-token")


@pytest.fixture(scope="module")
def browser_context(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """Headless Debian Chromium with a fresh profile, driven by Playwright.

    Module-scoped on purpose: Playwright's sync API keeps an event loop running
    in the main thread while it is open, which would break ``asyncio.run`` in
    every later test module.
    """
    if not CHROMIUM.exists() or shutil.which(str(CHROMIUM)) is None:
        pytest.skip("browser tests need Debian's chromium: apt-get install -y chromium")
    sync_api = pytest.importorskip(
        "playwright.sync_api",
        reason="browser tests need playwright: pip install -c constraints.txt playwright",
    )
    with sync_api.sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),
            executable_path=str(CHROMIUM),
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 1440, "height": 1000},
        )
        yield context
        context.close()


@pytest.fixture
def page(browser_context: Any) -> Iterator[Any]:
    """A fresh tab; closed after the test."""
    tab = browser_context.new_page()
    tab.set_default_timeout(10_000)
    yield tab
    tab.close()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """Where browser tests leave screenshots (git-ignored)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS
