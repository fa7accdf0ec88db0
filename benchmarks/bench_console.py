"""Cost of the experimenter console on the server's event loop, and its live delay.

The console shares the loop with the headset's socket, so what matters is the
loop time it takes per hub event: the fold (``ConsoleView.apply``, which adds
the min-pooled sector rays to a step) once, then the JSON encoding and send
per console. The delay is from ``hub.publish`` to a console's socket having
the frame.

Script (figures in ``benchmarks/README.md``)::

    nice -n 10 .venv/bin/python benchmarks/bench_console.py --consoles 1 3 10 --browser

``--browser`` also times the page itself in headless Chromium (Debian's
``/usr/bin/chromium``, the browser tests' set-up): a burst of step events and
how long until the page has applied the last one.

or the per-event costs through pytest-benchmark::

    .venv/bin/python -m pytest benchmarks/bench_console.py --benchmark-enable --benchmark-only
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import time
from typing import Any

import numpy as np
from aiohttp import ClientSession, web

from study.console import CONSOLE_SOCKET_PATH, add_console_routes
from study.console.routes import encode
from study.console.view import ConsoleView
from study.nav import World, random_scene
from study.protocol import default_nav_settings
from study.server.hub import EventFanOut


def step_event(step: int = 0) -> dict[str, Any]:
    """A step notice as the server publishes it: pose, g*, importance, the full scan."""
    scene = random_scene(np.random.default_rng(7), n_obstacles=5, scene_id="bench")
    scan = World(scene, default_nav_settings()).scan(scene.start)
    rng = np.random.default_rng(step)
    return {
        "kind": "step", "participant": "P001", "t": 12.5 + step * 0.1,
        "trial_id": "B1-T01", "attempt": 1, "step": step,
        "pose": scene.start.as_dict(),
        "velocity": {"v": 0.4, "omega": -0.1},
        "g_star": rng.random(15).tolist(),
        "importance": dict(zip(scene.obstacle_ids, rng.random(5).tolist(), strict=True)),
        "distances": scan.distances.tolist(), "hit_ids": scan.hit_ids(scene),
    }  # fmt: skip


def test_fold_one_step(benchmark: Any) -> None:
    view, event = ConsoleView(), step_event()
    prepared = benchmark(view.apply, event, 0.0)
    assert len(prepared["sector_rays"]) == 15


def test_encode_one_step(benchmark: Any) -> None:
    prepared = ConsoleView().apply(step_event(), 0.0)
    text = benchmark(encode, prepared)
    assert json.loads(text)["step"] == 0


class BenchHub(EventFanOut):
    """The least a hub does: the hub's fan-out, an empty snapshot, no controls."""

    def snapshot(self) -> dict[str, Any]:
        return {"study": "bench", "server": {}, "sessions": [{"participant": "P001"}]}

    async def control(self, action: str, reason: str | None = None, note: str | None = None) -> Any:
        return {"ok": True}


async def live_delays(consoles: int, events: int, rate_hz: float) -> list[float]:
    """Publish ``events`` steps at ``rate_hz`` to ``consoles`` sockets; delays to receipt."""
    hub = BenchHub()
    app = web.Application()
    add_console_routes(app, hub, token="bench")
    runner = web.AppRunner(app)
    await runner.setup()
    site = web.TCPSite(runner, "127.0.0.1", 0)
    await site.start()
    port = runner.addresses[0][1]
    sent: dict[int, float] = {}
    delays: list[float] = []
    async with ClientSession() as http:
        sockets = [
            await http.ws_connect(f"http://127.0.0.1:{port}{CONSOLE_SOCKET_PATH}?token=bench")
            for _ in range(consoles)
        ]
        for ws in sockets:
            await ws.receive()  # the snapshot

        async def read(ws: Any) -> None:
            for _ in range(events):
                frame = json.loads((await ws.receive()).data)
                delays.append(time.perf_counter() - sent[frame["step"]])

        readers = [asyncio.create_task(read(ws)) for ws in sockets]
        template = step_event()
        for step in range(events):
            sent[step] = time.perf_counter()
            hub.publish({**template, "step": step})
            await asyncio.sleep(1 / rate_hz)
        await asyncio.gather(*readers)
        for ws in sockets:
            await ws.close()
    await runner.cleanup()
    return delays


def browser_catch_up(bursts: tuple[int, ...] = (300, 1000)) -> list[tuple[int, float]]:
    """Seconds until the page has applied the last of a burst of step events."""
    import sys
    import tempfile
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the browser tests' helpers
    from playwright.sync_api import sync_playwright

    from tests.console.conftest import CHROMIUM, CHROMIUM_ARGS, LoopThread
    from tests.console.fake_hub import make_scene

    hub, loop_thread = BenchHub(), LoopThread()

    async def start() -> web.AppRunner:
        app = web.Application()
        add_console_routes(app, hub, token="bench")
        runner = web.AppRunner(app)
        await runner.setup()
        await web.TCPSite(runner, "127.0.0.1", 0).start()
        return runner

    runner = loop_thread.call(start())
    trial = {"kind": "trial", "participant": "P001", "trial_id": "B1-T01", "attempt": 1,
             "condition": {"name": "XAI+Lidar", "xai": True, "lidar": True},
             "scene": make_scene(1).to_dict()}  # fmt: skip
    event, results = step_event(), []
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            tempfile.mkdtemp(), executable_path=str(CHROMIUM), args=CHROMIUM_ARGS,
            headless=True, viewport={"width": 1440, "height": 1000},
        )  # fmt: skip
        page = context.new_page()
        page.goto(f"http://127.0.0.1:{runner.addresses[0][1]}/")
        page.wait_for_selector("#console-link.status-ok")
        loop_thread.loop.call_soon_threadsafe(hub.publish, trial)
        for count in bursts:

            def burst(count: int = count) -> None:
                for step in range(count):
                    hub.publish({**event, "step": step})

            start_time = time.perf_counter()
            loop_thread.loop.call_soon_threadsafe(burst)
            page.wait_for_function(
                f"window.consoleState.step && window.consoleState.step.step === {count - 1}",
                timeout=60_000,
            )
            results.append((count, time.perf_counter() - start_time))
        context.close()
    loop_thread.call(runner.cleanup())
    loop_thread.close()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=600)
    parser.add_argument("--rate", type=float, default=50.0, help="step events per second")
    parser.add_argument("--consoles", type=int, nargs="+", default=[1, 3])
    parser.add_argument("--browser", action="store_true", help="also time the page in Chromium")
    args = parser.parse_args()
    view, event = ConsoleView(), step_event()
    for label, function in (
        ("fold one step (ConsoleView.apply)", lambda: view.apply(event, 0.0)),
        (
            "fold and encode one step (once for all consoles)",
            lambda: encode(view.apply(event, 0.0)),
        ),
    ):
        times = []
        for _ in range(2000):
            start = time.perf_counter()
            function()
            times.append(time.perf_counter() - start)
        print(f"{label}: median {statistics.median(times) * 1e3:.3f} ms")
    for consoles in args.consoles:
        delays = asyncio.run(live_delays(consoles, args.events, args.rate))
        ms = np.array(delays) * 1e3
        print(
            f"{consoles} console(s), {args.events} steps at {args.rate:g}/s: publish -> received "
            f"median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms"
        )
    if args.browser:
        for count, seconds in browser_catch_up():
            print(
                f"page, burst of {count} step events: caught up after {seconds:.2f} s "
                f"({seconds / count * 1e3:.2f} ms per event)"
            )


if __name__ == "__main__":
    main()
