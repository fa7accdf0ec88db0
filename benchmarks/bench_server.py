"""Latency of the study server's live path over a loopback WebSocket.

One "round trip" is what a headset waits for every policy step: it sends a
``state`` frame (pose, goal, 360 distances and hit ids) and receives the
``step`` reply (decode, schema check, state, action, gradient, g*, object
importance, encode, both WebSocket hops).

Run as a script for the figures in ``benchmarks/README.md``; the server runs
in its own process, as it does beside a real headset::

    nice -n 10 .venv/bin/python benchmarks/bench_server.py [--states 2000] [--seconds 20]

or through pytest-benchmark (the single-headset round trip only)::

    .venv/bin/python -m pytest benchmarks/bench_server.py --benchmark-enable --benchmark-only

A seeded random actor stands in for the policy (same network shape, same cost).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing
import platform
import queue
import statistics
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import aiohttp
import numpy as np

from study.design.orders import BlockPlan, ParticipantPlan
from study.nav import World, random_scene
from study.nav.geometry import Pose, Scene
from study.nav.kinematics import unicycle_step
from study.protocol import default_nav_settings, load_protocol

TOKEN = "bench"
CLOCK_SPEED = 1000.0
"""The session clock's speed: the 1 s hold after a halt lasts 1 ms, so only steps are timed."""


@dataclass(frozen=True)
class _Scenario:
    id: str
    scene: Scene
    observer: Pose
    set_index: int | None


def _scenario() -> _Scenario:
    scene = random_scene(np.random.default_rng(7), n_obstacles=5, scene_id="bench")
    return _Scenario("bench", scene, Pose(-1.0, 1.0, 0.0), None)


def make_sessions(count: int) -> list[Any]:
    """``count`` sans-I/O sessions, 2 + 4 x 12 trials each, sharing one seeded random actor."""
    from study.policy.network import random_actor
    from study.sansio.plan import build_plan
    from study.sansio.session import Session, SessionContext
    from study.xai import Explainer

    protocol = load_protocol()
    settings = protocol.nav
    explainer = Explainer(random_actor(0), settings)
    scenario = _scenario()
    per_block = ("bench",) * protocol.design.trials_per_block
    blocks = tuple(
        BlockPlan(i + 1, c.name, i + 1, per_block) for i, c in enumerate(protocol.conditions)
    )
    sessions = []
    for p in range(1, count + 1):
        design = ParticipantPlan(p, 0, 0, ("bench", "bench"), blocks)
        plan = build_plan(protocol, design, {"bench": scenario}, study="bench")
        ctx = SessionContext(
            protocol,
            plan,
            explainer,
            settings,
            f"bench/P{p:03d}",
            require_consent=False,
            clock_speed=CLOCK_SPEED,
        )
        sessions.append(Session(ctx))
    return sessions


async def start_server(count: int, *, server_times_ms: list[float] | None = None) -> Any:
    """A real StudyServer with ``count`` participants and no recording.

    With ``server_times_ms``, each state's time inside the server (frame
    received -> step reply written) is appended to it.
    """
    from study.sansio.handshake import ServerConfig
    from study.server.app import StudyServer
    from study.server.hub import SessionHub
    from study.server.runtime import SessionRuntime

    class TimedRuntime(SessionRuntime):
        async def receive(self, message: Any, received_at: float) -> Any:
            result = await super().receive(message, received_at)
            first = result.messages[0].TYPE if result.messages else None
            if server_times_ms is not None and first == "step":
                server_times_ms.append((time.perf_counter() - received_at) * 1e3)
            return result

    hub = SessionHub("bench")
    runtimes = []
    for session in make_sessions(count):
        runtime = TimedRuntime(session, recorder=None, hub=hub)
        hub.add_session(runtime)
        runtimes.append(runtime)
    server = StudyServer(runtimes, hub, ServerConfig(token=TOKEN, port=0, timeout_s=60.0))
    await server.start()
    return server


def _serve_in_process(count: int, requests: Any, results: Any) -> None:
    """The server process: its port first, then on each ``"times"`` request the server-side
    times since the last one; ``"stop"`` ends it."""

    async def main() -> None:
        times: list[float] = []
        server = await start_server(count, server_times_ms=times)
        results.put(server.port)
        while True:
            try:
                request = requests.get_nowait()
            except queue.Empty:
                await asyncio.sleep(0.1)
                continue
            if request == "stop":
                break
            results.put(list(times))
            times.clear()
        await server.stop()

    asyncio.run(main())


class BenchHeadset:
    """A headset that drives the robot as a real one does: it integrates each ``step``'s
    velocity and casts the lidar at the new pose (the server checks both), outside the
    timed round trip."""

    def __init__(self, number: int) -> None:
        self.number = number
        self.seq = 0
        self.step = 0
        self.settings = default_nav_settings()
        self.scene = _scenario().scene
        self.world = World(self.scene, self.settings)
        self.pose = self.scene.start
        self._tail = self._state_tail()
        self.ws: aiohttp.ClientWebSocketResponse | None = None

    def _state_tail(self) -> str:
        """The part of a ``state`` frame after its ids: pose, goal and the scan at the pose."""
        scan = self.world.scan(self.pose)
        body = {
            "pose": self.pose.as_dict(),
            "goal": {"x": self.scene.goal[0], "y": self.scene.goal[1]},
            "distances": scan.distances.tolist(),
            "hit_ids": scan.hit_ids(self.scene),
        }
        return json.dumps(body)[1:]

    def follow(self, velocity: Mapping[str, float]) -> None:
        """Move the robot by a ``step`` reply's velocity; the next state reports the new pose."""
        self.pose = unicycle_step(self.pose, velocity["v"], velocity["omega"], self.settings.dt)
        self._tail = self._state_tail()

    def restart(self) -> None:
        """A new attempt starts at the scenario's start."""
        self.pose, self.step = self.scene.start, 0
        self._tail = self._state_tail()

    async def connect(self, client: aiohttp.ClientSession, url: str) -> None:
        self.ws = await client.ws_connect(url, max_msg_size=0)
        # Answer the forms before the first trial so only policy steps are timed.
        hello = {
            "type": "hello",
            "protocol_version": "1.0.0",
            "app_version": "bench",
            "device_id": f"bench-{self.number}",
            "token": TOKEN,
            "participant": f"P{self.number:03d}",
        }
        await self.ws.send_str(json.dumps(hello))
        await self.ws.receive_json()
        await self.ws.send_str('{"type": "ready"}')
        await self.ws.receive_json()
        demographics = {
            "age": 30,
            "gender": "diverse",
            "vision": "normal",
            "experience_arvr": 1,
            "experience_robotics": 1,
            "experience_ai": 1,
        }
        await self.ws.send_str(
            json.dumps({"type": "demographics", "seq": 1, "answers": demographics})
        )
        await self.ws.receive_json()
        await self.ws.send_str('{"type": "instructions_done", "seq": 2}')
        self.seq = 2
        trial = await self.ws.receive_json()
        self.trial_id, self.attempt = trial["trial_id"], trial["attempt"]
        await self._event({"type": "a_press"})
        await self.ws.receive_json()

    async def _event(self, body: dict[str, Any]) -> None:
        assert self.ws is not None
        self.seq += 1
        await self.ws.send_str(
            json.dumps(
                {**body, "seq": self.seq, "trial_id": self.trial_id, "attempt": self.attempt}
            )
        )

    async def round_trip(self) -> float:
        """One state -> its step, in seconds; after the halt, rank and start the next trial."""
        assert self.ws is not None
        self.seq += 1
        head = (
            f'{{"type": "state", "seq": {self.seq}, "trial_id": "{self.trial_id}", '
            f'"attempt": {self.attempt}, "step": {self.step}, "t": {self.step / 10}, '
        )
        frame = head + self._tail
        started = time.perf_counter()
        await self.ws.send_str(frame)
        reply = await self.ws.receive()
        elapsed = time.perf_counter() - started
        assert '"step"' in reply.data[:20], reply.data[:200]
        self.step += 1
        if self.step == 30:
            await self._next_trial()
        else:
            self.follow(json.loads(reply.data)["velocity"])
        return elapsed

    async def _next_trial(self) -> None:
        """Rank after the halt, answer a questionnaire if one comes, press A on the next trial."""
        assert self.ws is not None
        halt = await self.ws.receive_json()
        assert halt["type"] == "halt", halt
        await asyncio.sleep(halt["hold_s"] / CLOCK_SPEED)  # the session's (sped-up) hold
        ranking = {"ranking": halt["object_ids"], "revisions": 0, "response_time_s": 1.0}
        await self._event({"type": "ranking", **ranking})
        message = await self.ws.receive_json()
        if message["type"] == "questionnaire_form":
            self.seq += 1
            answers = {item["id"]: 4 for item in message["items"]}
            body = {"type": "questionnaire", "seq": self.seq, "block": message["block"]}
            await self.ws.send_str(json.dumps({**body, "answers": answers}))
            message = await self.ws.receive_json()
        assert message["type"] == "trial", message
        self.trial_id, self.attempt = message["trial_id"], message["attempt"]
        self.restart()
        await self._event({"type": "a_press"})
        await self.ws.receive_json()


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


async def measure(
    url: str,
    *,
    states: int,
    seconds: float,
    headsets: int,
    server_times: Callable[[], list[float]],
) -> dict[str, Any]:
    """Both runs; ``server_times()`` returns the server-side times since its last call (ms)."""
    async with aiohttp.ClientSession() as client:
        single = BenchHeadset(1)
        await single.connect(client, url)
        for _ in range(50):
            await single.round_trip()
        one = [await single.round_trip() for _ in range(states)]
        await single.ws.close()  # type: ignore[union-attr]
        single_server = server_times()

        crowd = [BenchHeadset(p) for p in range(2, headsets + 2)]
        for h in crowd:
            await h.connect(client, url)
        latencies: list[float] = []
        late = 0

        async def stream(h: BenchHeadset, offset: float) -> None:
            nonlocal late
            start = time.perf_counter() + offset
            for k in range(int(seconds * 10)):
                due = start + k * 0.1
                wait = due - time.perf_counter()
                if wait > 0:
                    await asyncio.sleep(wait)
                else:
                    late += 1
                latencies.append(await h.round_trip())

        await asyncio.gather(*(stream(h, i * 0.1 / headsets) for i, h in enumerate(crowd)))
        crowd_server = server_times()
    ms = 1e3
    return {
        "single_median_ms": statistics.median(one) * ms,
        "single_p99_ms": percentile(one, 99) * ms,
        "single_states": len(one),
        "single_server_median_ms": statistics.median(single_server),
        "single_server_p99_ms": percentile(single_server, 99),
        "crowd_headsets": headsets,
        "crowd_median_ms": statistics.median(latencies) * ms,
        "crowd_p99_ms": percentile(latencies, 99) * ms,
        "crowd_max_ms": max(latencies) * ms,
        "crowd_server_median_ms": statistics.median(crowd_server),
        "crowd_server_p99_ms": percentile(crowd_server, 99),
        "crowd_states": len(latencies),
        "crowd_late_sends": late,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--states", type=int, default=1200, help="single-headset round trips (at most 1500)"
    )
    parser.add_argument(
        "--seconds", type=float, default=20.0, help="duration of the 24-headset run"
    )
    parser.add_argument("--headsets", type=int, default=24)
    args = parser.parse_args()
    context = multiprocessing.get_context("spawn")
    requests, results = context.Queue(), context.Queue()
    server = context.Process(
        target=_serve_in_process, args=(args.headsets + 1, requests, results), daemon=True
    )
    server.start()

    def server_times() -> list[float]:
        requests.put("times")
        times: list[float] = results.get(timeout=60)
        return times

    try:
        port = results.get(timeout=120)
        url = f"ws://127.0.0.1:{port}/ws/headset"
        result = asyncio.run(
            measure(
                url,
                states=args.states,
                seconds=args.seconds,
                headsets=args.headsets,
                server_times=server_times,
            )
        )
        requests.put("stop")
        server.join(timeout=30)
    finally:
        if server.is_alive():
            server.terminate()
            server.join()
    print(f"python {platform.python_version()}, {multiprocessing.cpu_count()} cores")
    for key, value in result.items():
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")


def test_state_round_trip(benchmark: Any) -> None:
    """One state -> step round trip on a persistent loopback connection (server in-process)."""

    async def setup() -> tuple[Any, aiohttp.ClientSession, BenchHeadset]:
        server = await start_server(1)
        client = aiohttp.ClientSession()
        headset = BenchHeadset(1)
        await headset.connect(client, server.url)
        return server, client, headset

    loop = asyncio.new_event_loop()
    try:
        server, client, headset = loop.run_until_complete(setup())
        benchmark.pedantic(
            lambda: loop.run_until_complete(headset.round_trip()), rounds=500, warmup_rounds=20
        )
        loop.run_until_complete(client.close())
        loop.run_until_complete(server.stop())
    finally:
        loop.close()


def test_state_sans_io(benchmark: Any) -> None:
    """The server's own work per state, no sockets: decode, transition (policy, g*, importance),
    encode the step. A fresh attempt every 30 states keeps the trial's step list realistic."""
    from study.sansio.codec import Codec, encode
    from study.sansio.outgoing import Step
    from study.sansio.session import Phase

    (session,) = make_sessions(1)
    session.start(0.0)
    codec = Codec(rays=360, range_m=6.0)
    headset = BenchHeadset(1)
    for frame in (
        '{"type": "demographics", "seq": 1, "answers": {"age": 30, "gender": "diverse", '
        '"vision": "normal", "experience_arvr": 1, "experience_robotics": 1, "experience_ai": 1}}',
        '{"type": "instructions_done", "seq": 2}',
        '{"type": "a_press", "seq": 3, "trial_id": "T1", "attempt": 1}',
    ):
        session.receive(codec.decode(frame), 0.0)
    headset.seq, headset.trial_id, headset.attempt = 3, "T1", 1

    def one_state() -> None:
        if session.state.phase is not Phase.DRIVING:
            session.control("repeat", 0.0, reason="benchmark")
            headset.seq += 1
            headset.attempt += 1
            press = {"type": "a_press", "seq": headset.seq, "trial_id": "T1"}
            session.receive(codec.decode(json.dumps({**press, "attempt": headset.attempt})), 0.0)
            headset.restart()
        headset.seq += 1
        frame = (
            f'{{"type": "state", "seq": {headset.seq}, "trial_id": "T1", '
            f'"attempt": {headset.attempt}, "step": {headset.step}, "t": 0.0, ' + headset._tail
        )
        result = session.receive(codec.decode(frame), 0.0)
        for message in result.messages:
            encode(message)
        step = result.messages[0]
        assert isinstance(step, Step), step
        headset.step += 1
        headset.follow(step.velocity)

    benchmark.pedantic(one_state, rounds=2000, warmup_rounds=50)


def _typed_step() -> Any:
    """A ``step`` as the session sends it: 15 floats of ``g_star``, five importances."""
    from study.sansio.outgoing import Step

    return Step(
        trial_id="T1",
        attempt=1,
        step=3,
        action=(0.1, -0.2),
        velocity={"v": 0.3, "omega": 0.1},
        g_star=tuple(0.01 * i for i in range(15)),
        importance={f"o{i}": 0.1 * i for i in range(5)},
    ).with_ack(12)


def test_encode_typed_step(benchmark: Any) -> None:
    """``encode`` of a typed ``step`` (``to_wire`` then compact JSON), once per state."""
    from study.sansio.codec import encode

    step = _typed_step()
    assert benchmark(encode, step) == json.dumps(step.to_wire(), separators=(",", ":"))


def test_encode_step_as_dict(benchmark: Any) -> None:
    """The floor under it: ``json.dumps`` of the same step already a dict."""
    wire = _typed_step().to_wire()
    benchmark(json.dumps, wire, separators=(",", ":"), allow_nan=False)


if __name__ == "__main__":
    main()
