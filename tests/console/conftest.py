"""Fixtures for the console tests: a console server in a thread, and headless Chromium.

The browser is Debian's ``/usr/bin/chromium`` driven by Playwright's Python
package (no browser download). Without it the browser tests skip and say what
to install.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import os
import secrets
import shutil
import threading
from collections.abc import Callable, Coroutine, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar
from urllib.parse import urlencode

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

RECORD_PHASES = """() => {
  window.__phases = [];
  const title = document.querySelector('#phase-title');
  const detail = document.querySelector('#phase-detail');
  const note = () => {
    const text = `${title.textContent} | ${detail.textContent}`;
    if (window.__phases[window.__phases.length - 1] !== text) window.__phases.push(text);
  };
  new MutationObserver(note).observe(document.querySelector('.phase-now'),
    { subtree: true, childList: true, characterData: true });
  note();
}"""
"""Collects, in the page, each phase title and detail the moment it is drawn."""
T = TypeVar("T")


def machine_load() -> float:
    """How many times busier than one process per core the machine is now (at least 1): the
    last minute's load average per core."""
    return max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1))


def scaled(seconds: float) -> float:
    """A wait's deadline on this machine now: ``seconds`` (enough on an idle machine) times
    :func:`machine_load`. Tests wait on a condition; the deadline only says when to give up."""
    return seconds * machine_load()


SESSION_TEST_LIMIT_S = 300
"""pytest-timeout's limit (pyproject.toml) for one test on an idle machine."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The console's live-session tests get pytest-timeout's limit scaled to the machine's load
    (at collection), like their waits: a whole session takes longer with both cores busy."""
    here = Path(__file__).parent
    for item in items:
        if item.path.is_relative_to(here) and item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.timeout(scaled(SESSION_TEST_LIMIT_S)))


class LoopThread:
    """An asyncio event loop in a daemon thread: the server side of a browser test.

    Playwright's sync API owns the main thread's loop, so the servers run here.
    """

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name="console-test-loop")
        self.thread.daemon = True
        self.thread.start()

    def call(self, coroutine: Coroutine[Any, Any, T], timeout: float = 30.0) -> T:
        """Run ``coroutine`` on the loop and wait for its result."""
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(timeout)

    def submit(self, coroutine: Coroutine[Any, Any, T]) -> concurrent.futures.Future[T]:
        """Start ``coroutine`` on the loop without waiting."""
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop)

    def close(self) -> None:
        """Cancel what still runs (a headset, a scripted session), then stop the loop."""

        async def cancel_the_rest() -> None:
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        self.call(cancel_the_rest())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
        self.loop.close()


@dataclass
class ThreadedServer:
    """An aiohttp app serving on 127.0.0.1 from a :class:`LoopThread`."""

    loop_thread: LoopThread
    url: str

    def call(self, coroutine: Coroutine[Any, Any, T], timeout: float = 30.0) -> T:
        return self.loop_thread.call(coroutine, timeout)


def serve_in_thread(make_app: Callable[[], web.Application]) -> Iterator[ThreadedServer]:
    """Serve ``make_app()`` (built on the loop thread) until the generator closes."""
    loop_thread = LoopThread()

    async def start() -> web.AppRunner:
        runner = web.AppRunner(make_app())
        await runner.setup()
        await web.TCPSite(runner, "127.0.0.1", 0).start()
        return runner

    runner = loop_thread.call(start())
    try:
        yield ThreadedServer(loop_thread, f"http://127.0.0.1:{runner.addresses[0][1]}")
    finally:
        loop_thread.call(runner.cleanup())
        loop_thread.close()


@dataclass
class ConsoleServer:
    """A console served from a :class:`FakeHub`; every console presents ``token``."""

    server: ThreadedServer
    hub: FakeHub
    token: str

    @property
    def url(self) -> str:
        return self.server.url

    def page_url(self, *, with_token: bool = True, participant: str | None = None) -> str:
        """The page's address, as ``xvr serve`` prints it (``with_token``) or bare."""
        query = {"token": self.token} if with_token else {}
        if participant is not None:
            query["participant"] = participant
        return f"{self.url}/" + (f"?{urlencode(query)}" if query else "")


def start_console_server() -> Iterator[ConsoleServer]:
    # A fresh token per server: the module's browser keeps every cookie it was given.
    token = secrets.token_urlsafe(12)
    hub = FakeHub()

    def make_app() -> web.Application:
        app = web.Application()
        add_console_routes(app, hub, token=token)
        return app

    for server in serve_in_thread(make_app):
        yield ConsoleServer(server, hub, token)


@pytest.fixture
def console_server() -> Iterator[ConsoleServer]:
    """A loopback console over a fresh FakeHub (it asks for its token, as every console does)."""
    yield from start_console_server()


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
    tab.set_default_timeout(scaled(60) * 1000)  # condition waits: the limit only shows on failure
    yield tab
    tab.close()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """Where browser tests leave screenshots (git-ignored)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS


@dataclass
class LiveStudy:
    """``xvr serve``'s server in-process (the console included) with a virtual headset to start."""

    loop_thread: LoopThread
    server: Any
    inputs: Any
    data_dir: Path

    @property
    def origin(self) -> str:
        return f"http://127.0.0.1:{self.server.port}"

    @property
    def page_url(self) -> str:
        """The console's address as ``xvr serve`` prints it, with the console token."""
        return str(self.server.console_url("127.0.0.1"))

    @property
    def runtime(self) -> Any:
        return self.server.runtimes[0]

    def start_headset(
        self, speed: float, drop_rate: float = 0.0, absence: Any = None
    ) -> concurrent.futures.Future[Any]:
        """The virtual headset with a simulated participant, ``speed`` times real time on an
        idle machine and that divided by :func:`machine_load` on a busy one, so the page (which
        draws every step) keeps pace with the session it is asked to steer; ``drop_rate``: the
        chance it drops its link after a message (then it reconnects); ``absence``: a
        :class:`study.sim.headset.Absence` the participant plays (out of VR once)."""
        from study.sim.headset import HeadsetCore
        from study.sim.link import HeadsetOptions, run_headset
        from study.sim.participant import SimulatedParticipant, load_model

        person = SimulatedParticipant.create(load_model(), seed=0, number=1)
        core = HeadsetCore(
            person, protocol=self.inputs.protocol, settings=self.inputs.settings, absence=absence
        )
        options = HeadsetOptions(
            url=self.server.url,
            token=self.server.token,
            participant_id="P001",
            speed=speed / machine_load(),
            drop_rate=drop_rate,
            drop_seed=3,
        )
        return self.loop_thread.submit(run_headset(core, options))

    def heartbeats_answered(self, count: int) -> None:
        """Return once the server has answered ``count`` more heartbeats of the headset (the
        hub's ``heartbeat`` events), within a deadline scaled to the machine."""

        async def answered() -> None:
            events = self.server.hub.subscribe()
            try:
                async with asyncio.timeout(scaled(30)):
                    seen = 0
                    while seen < count:
                        seen += (await events.get())["kind"] == "heartbeat"
            finally:
                self.server.hub.unsubscribe(events)

        self.loop_thread.call(answered(), timeout=scaled(30) + 5)

    def session_snapshot(self) -> dict[str, Any]:
        """The server's own view of the session (read on its loop)."""

        async def read() -> dict[str, Any]:
            return dict(self.runtime.snapshot())

        return self.loop_thread.call(read())


def start_live_study(tmp_path: Path, host: str) -> Iterator[LiveStudy]:
    """One participant's real session (2 trials per block, synthetic scenarios, random policy)."""
    from study.server.launch import start_study_server
    from tests.fixtures import reduced_protocol, synthetic_inputs

    inputs = synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=2), study="consoletest")
    data_dir = tmp_path / "raw"
    loop_thread = LoopThread()
    server = loop_thread.call(
        start_study_server(
            "consoletest",
            [1],
            data_dir=data_dir,
            inputs=inputs,
            host=host,
            port=0,
            console=add_console_routes,
        )
    )
    try:
        yield LiveStudy(loop_thread, server, inputs, data_dir)
    finally:
        loop_thread.call(server.stop())
        loop_thread.close()


@pytest.fixture
def live_study(tmp_path: Path) -> Iterator[LiveStudy]:
    """The real server on loopback, as ``xvr serve`` runs by default."""
    yield from start_live_study(tmp_path, "127.0.0.1")


@pytest.fixture
def lab_network_study(tmp_path: Path) -> Iterator[LiveStudy]:
    """The real server bound to every interface (``--host 0.0.0.0``); tests still connect
    over 127.0.0.1, which the server then treats like any lab-network address."""
    yield from start_live_study(tmp_path, "0.0.0.0")


@pytest.fixture
def lobby_study(tmp_path: Path) -> Iterator[LiveStudy]:
    """``xvr serve`` without ``--participant``: no session until the console starts one."""
    from study.server.launch import start_lobby_server
    from tests.fixtures import reduced_protocol, synthetic_inputs

    inputs = synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=2), study="lobbytest")
    data_dir, ledger_dir = tmp_path / "raw", tmp_path / "ledger"
    ledger_dir.mkdir()
    loop_thread = LoopThread()
    server = loop_thread.call(
        start_lobby_server(
            inputs, data_dir=data_dir, ledger_dir=ledger_dir, port=0, console=add_console_routes
        )
    )
    try:
        yield LiveStudy(loop_thread, server, inputs, data_dir)
    finally:
        loop_thread.call(server.stop())
        loop_thread.close()
