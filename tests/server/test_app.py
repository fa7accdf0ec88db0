"""The real server on a loopback port: handshake, bad frames, reconnect, takeover, hub, resume."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from study.client import add_client_routes
from study.recording.folders import example_info
from study.recording.reader import read_table
from study.recording.writer import SessionRecorder
from study.sansio.codec import TRANSPORT_LIMIT_BYTES, Codec
from study.sansio.handshake import ServerConfig
from study.sansio.session import Phase, Session, SessionContext
from study.server.app import PageRoutes, StudyServer
from study.server.hub import SessionHub
from study.server.launch import resume_progress
from study.server.runtime import SessionRuntime
from tests.server.helpers import TOKEN, ScriptedHeadset, context, hello

pytestmark = pytest.mark.network

FAST = 100.0
"""The test sessions' clock speed: the hold the headset waits out is hold_s / 100."""


def run(coroutine: Awaitable[Any]) -> Any:
    return asyncio.run(asyncio.wait_for(coroutine, timeout=60))  # type: ignore[arg-type]


async def serve(
    ctxs: list[SessionContext],
    *,
    data_dir: Path | None = None,
    resume: bool = False,
    client: PageRoutes | None = None,
    **config: Any,
) -> StudyServer:
    hub = SessionHub("test")
    runtimes = []
    for ctx in ctxs:
        recorder = None
        session = Session(ctx)
        if data_dir is not None:
            recorder = SessionRecorder.open(
                data_dir, "test", ctx.plan.participant, info=example_info(), resume=resume
            )
            if resume:
                session = Session(ctx, resume_progress(ctx, recorder.resume_point))
        runtime = SessionRuntime(session, recorder=recorder, hub=hub)
        hub.add_session(runtime)
        runtimes.append(runtime)
    server = StudyServer(runtimes, hub, ServerConfig(token=TOKEN, port=0, **config), client=client)
    await server.start()
    return server


async def receive(ws: aiohttp.ClientWebSocketResponse) -> dict[str, Any]:
    frame = await ws.receive(timeout=10)
    assert frame.type is aiohttp.WSMsgType.TEXT, frame
    return json.loads(frame.data)  # type: ignore[no-any-return]


async def drive(
    ws: aiohttp.ClientWebSocketResponse,
    headset: ScriptedHeadset,
    *,
    stop: Callable[[dict[str, Any]], bool] = lambda m: m["type"] == "done",
) -> list[dict[str, Any]]:
    """Play the scripted headset over the socket until ``stop`` holds for a message."""
    seen = []
    while True:
        message = await receive(ws)
        seen.append(message)
        if stop(message):
            return seen
        hold = headset.wait_before(message)
        if hold:
            await asyncio.sleep(hold)  # the protocol's hold (a requirement, not a timing assertion)
        for frame in headset.respond(message):
            await ws.send_str(frame)


def test_a_session_runs_and_is_recorded_over_a_real_socket(tmp_path: Path) -> None:
    async def scenario() -> None:
        ctx = context(trials_per_block=1, clock_speed=FAST)
        server = await serve([ctx], data_dir=tmp_path)
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            welcome = await receive(ws)
            assert welcome["type"] == "welcome" and welcome["participant"] == "P001"
            # what the server decides reaches the headset, which copies none of it
            assert welcome["reconnect_delays_s"] == [0.5, 1.0, 2.0]
            assert welcome["server_silence_s"] == 3.0
            assert welcome["robot_radius_m"] == ctx.protocol.nav.robot.radius_m
            await ws.send_str(json.dumps({"type": "ready"}))
            seen = await drive(ws, ScriptedHeadset(clock_speed=FAST))
            assert [m for m in seen if m["type"] == "error"] == []
        await server.wait_done()
        assert server.runtimes[0].finished == "completed"
        await server.stop()

    run(scenario())
    trials = read_table(tmp_path / "test" / "P001", "trials").to_pandas()
    assert len(trials) == 2 + 4 and set(trials["status"]) == {"completed"}
    steps = read_table(tmp_path / "test" / "P001", "steps").to_pandas()
    assert len(steps) == 6 * 30


@pytest.mark.parametrize(
    ("first_frame", "code", "close_code"),
    [
        (hello(token="wrong"), "bad_token", 4001),
        (hello(protocol_version="2.0.0"), "version_mismatch", 4002),
        (hello(protocol_version="1.9.0"), "version_mismatch", 4002),
        # the version is judged before the schema: a newer minor may bring new fields
        (hello(protocol_version="1.9.0", hand="left"), "version_mismatch", 4002),
        (hello(hand="left"), "hello_required", 4003),
        ('{"type": "ready"}', "hello_required", 4003),
        ("not json", "hello_required", 4003),
        (hello(participant="P099"), "no_session", 4004),
    ],
)
def test_a_bad_handshake_gets_only_a_refusal(first_frame: str, code: str, close_code: int) -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(first_frame)
            refusal = await receive(ws)
            assert refusal["type"] == "refused" and refusal["code"] == code
            assert set(refusal) == {"type", "code", "reason"}
            closing = await ws.receive(timeout=10)
            assert closing.type is aiohttp.WSMsgType.CLOSE and ws.close_code == close_code
        # the server keeps serving
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            assert (await receive(ws))["type"] == "welcome"
        await server.stop()

    run(scenario())


def test_bad_frames_mid_session_are_answered_and_the_session_goes_on() -> None:
    bad = [
        "{broken",
        '{"type": "heartbeat", "t": NaN}',
        '{"type": "a_press", "seq": 1, "trial_id": "T1", "attempt": 1}',
        '{"type": "instructions_done", "seq": 9}',
        '{"type": "freeform", "seq": 2, "answers": {"FQ1": "' + "x" * 70_000 + '"}}',
        hello(),
    ]
    expected = [
        "malformed_json",
        "non_finite_number",
        "wrong_state",
        "out_of_order",
        "frame_too_large",
        "already_connected",
    ]

    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            await receive(ws)
            codes = []
            for frame in bad:
                await ws.send_str(frame)
                error = await receive(ws)
                assert error["type"] == "error" and error["reason"]
                codes.append(error["code"])
            assert codes == expected
            await ws.send_bytes(b"\x00\x01")
            assert (await receive(ws))["code"] == "malformed_json"
            await ws.send_str(json.dumps({"type": "heartbeat", "t": 1.25}))
            assert (await receive(ws))["t"] == 1.25
            headset = ScriptedHeadset(clock_speed=FAST)
            headset.seq = 1  # the refused a_press used seq 1
            await ws.send_str(json.dumps({"type": "ready"}))
            await drive(ws, headset, stop=lambda m: m["type"] == "instructions")
        await server.stop()

    run(scenario())


def test_a_frame_beyond_the_transport_limit_closes_only_that_link() -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            await receive(ws)
            await ws.send_str("x" * 1_100_000)
            closing = await ws.receive(timeout=10)
            assert closing.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)
            assert ws.close_code == 1009
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            assert (await receive(ws))["type"] == "welcome"
        await server.stop()

    run(scenario())


def test_a_frame_of_exactly_the_transport_limit_is_answered_and_the_link_stays() -> None:
    """1 MiB is the limit, not beyond it: ``frame_too_large``; one byte more closes (1009)."""

    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            await receive(ws)
            await ws.send_str("x" * TRANSPORT_LIMIT_BYTES)
            error = await receive(ws)
            assert error["type"] == "error" and error["code"] == "frame_too_large"
            await ws.send_str(json.dumps({"type": "ready"}))
            assert (await receive(ws))["type"] == "demographics_form"  # the link is still open
            await ws.send_str("x" * (TRANSPORT_LIMIT_BYTES + 1))
            await ws.receive(timeout=10)
            assert ws.close_code == 1009
        await server.stop()

    run(scenario())


def test_reconnect_mid_drive_resumes_and_records_each_step_once(tmp_path: Path) -> None:
    async def scenario() -> None:
        ctx = context(trials_per_block=1, clock_speed=FAST)
        server = await serve([ctx], data_dir=tmp_path)
        headset = ScriptedHeadset(clock_speed=FAST)
        async with aiohttp.ClientSession() as client:
            ws = await client.ws_connect(server.url)
            await ws.send_str(hello())
            welcome = await receive(ws)
            await ws.send_str(json.dumps({"type": "ready"}))
            # play into the first drive, then send a state and drop before reading its reply
            seen = await drive(ws, headset, stop=lambda m: m["type"] == "step" and m["step"] == 4)
            unacked = headset.respond(seen[-1])  # state 5, sent but its reply never read
            await ws.send_str(unacked[0])
            await ws.close()
            ws = await client.ws_connect(server.url)
            await ws.send_str(hello(session_id=welcome["session_id"]))
            again = await receive(ws)
            assert again["resumed"] is True and again["ack"] == json.loads(unacked[0])["seq"]
            # resend the event the server has already processed: a duplicate, with its reply
            await ws.send_str(unacked[0])
            duplicate = await receive(ws)
            assert duplicate == {"type": "ack", "ack": again["ack"], "duplicate": again["ack"]}
            step = await receive(ws)
            assert step["type"] == "step" and step["step"] == 5
            await ws.send_str(json.dumps({"type": "ready"}))
            sync = [await receive(ws), await receive(ws)]
            assert [m["type"] for m in sync] == ["trial", "drive"] and sync[1]["next_step"] == 6
            # the drive command says where the robot stands; the headset goes on from there
            for frame in headset.respond(sync[1]):
                await ws.send_str(frame)
            await drive(ws, headset)
            await ws.close()
        await server.wait_done()
        await server.stop()

    run(scenario())
    steps = read_table(tmp_path / "test" / "P001", "steps").to_pandas()
    first = steps[(steps["phase"] == "training") & (steps["trial_index"] == 1)]
    assert list(first["step"]) == list(range(30))


def test_a_newer_connection_takes_over_the_session() -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        async with aiohttp.ClientSession() as client:
            old = await client.ws_connect(server.url)
            await old.send_str(hello())
            welcome = await receive(old)
            new = await client.ws_connect(server.url)
            await new.send_str(
                hello(session_id=welcome["session_id"], session_secret=welcome["session_secret"])
            )
            assert (await receive(new))["resumed"] is True
            replaced = await receive(old)
            assert replaced == {
                "type": "refused",
                "code": "replaced",
                "reason": "a newer connection took over this session",
            }
            await new.close()
            await old.close()
        await server.stop()

    run(scenario())


def test_the_hub_streams_events_and_pauses_the_headset() -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        queue = server.hub.subscribe()
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            await receive(ws)
            await ws.send_str(json.dumps({"type": "ready"}))
            await drive(
                ws,
                ScriptedHeadset(clock_speed=FAST),
                stop=lambda m: m["type"] == "step" and m["step"] == 2,
            )
            result = await server.hub.control("pause", reason="adjusting the strap")
            assert result == {"ok": True, "code": None, "reason": None}
            paused = await receive(ws)
            while paused["type"] != "paused":
                paused = await receive(ws)
            assert paused["reason"] == "adjusting the strap"
            refused = await server.hub.control("skip")
            assert refused["ok"] is False and refused["code"] == "reason_required"
            snapshot = server.hub.snapshot()
            (session,) = snapshot["sessions"]
            assert session["phase"] == "paused" and session["paused_from"] == "driving"
            assert session["connected"] is True
        kinds = set()
        while not queue.empty():
            event = queue.get_nowait()
            assert event["participant"] == "P001" and "t" in event
            kinds.add(event["kind"])
        assert {"connection", "phase", "step", "control"} <= kinds
        await server.stop()

    run(scenario())


def test_a_server_stopped_mid_trial_resumes_after_the_last_recorded_trial(tmp_path: Path) -> None:
    """stop() in a drive, then --resume; a real SIGKILL of the server process is
    tests/sim/test_faults.py::test_a_killed_server_resumed_with_resume_loses_and_duplicates_nothing.
    """

    async def first_run() -> str:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)], data_dir=tmp_path)
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            welcome = await receive(ws)
            await ws.send_str(json.dumps({"type": "ready"}))
            # complete the two training trials, stop in the drive of the first study trial
            await drive(
                ws,
                ScriptedHeadset(clock_speed=FAST),
                stop=lambda m: m["type"] == "step" and m.get("trial_id") == "B1-T01",
            )
        await server.stop()
        return str(welcome["session_id"])

    async def second_run(old_session: str) -> None:
        restarted = context(trials_per_block=1, clock_speed=FAST, session_id="test/P001/run2")
        server = await serve([restarted], data_dir=tmp_path, resume=True)
        assert server.runtimes[0].session.state.phase is Phase.TRIAL_READY
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello(session_id=old_session))
            welcome = await receive(ws)
            assert welcome["resumed"] is False and welcome["session_id"] != old_session
            await ws.send_str(json.dumps({"type": "ready"}))
            trial = await receive(ws)
            assert (trial["trial_id"], trial["attempt"]) == ("B1-T01", 2)
            headset = ScriptedHeadset(clock_speed=FAST)
            for frame in headset.respond(trial):
                await ws.send_str(frame)
            await drive(ws, headset)
        await server.wait_done()
        await server.stop()

    old = run(first_run())
    run(second_run(old))
    trials = read_table(tmp_path / "test" / "P001", "trials").to_pandas()
    keys = list(zip(trials["phase"], trials["trial_index"], trials["attempt"], strict=True))
    assert len(keys) == len(set(keys))
    first_study = trials[(trials["phase"] == "study") & (trials["trial_index"] == 1)]
    assert sorted(first_study["status"]) == ["aborted", "completed"]
    assert set(trials[trials["status"] == "completed"]["trial_index"]) == {1, 2, 3, 4}


def test_stopping_with_a_headset_connected_logs_its_drop_before_closing(tmp_path: Path) -> None:
    """The drop that the stop itself causes is recorded (once), not lost to a closed recorder."""

    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)], data_dir=tmp_path)
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            await receive(ws)
            await ws.send_str(json.dumps({"type": "ready"}))
            await receive(ws)
            await server.stop()

    run(scenario())
    events = read_table(tmp_path / "test" / "P001", "events").to_pylist()
    links = [json.loads(e["payload"]) for e in events if e["kind"] == "connection"]
    assert [link["connected"] for link in links] == [True, False], links


def test_a_silent_headset_times_out_and_can_come_back() -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)], timeout_s=0.3)
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(server.url) as ws:
                await ws.send_str(hello())
                welcome = await receive(ws)
                refusal = await receive(ws)
                assert refusal["type"] == "refused" and refusal["code"] == "timeout"
                await ws.receive(timeout=10)
                assert ws.close_code == 4006
            async with client.ws_connect(server.url) as ws:
                await ws.send_str(hello(session_id=welcome["session_id"]))
                assert (await receive(ws))["resumed"] is True
                await ws.send_str(json.dumps({"type": "heartbeat", "t": 3.0}))
                ack = await receive(ws)
                assert ack["type"] == "heartbeat_ack" and ack["t"] == 3.0
        await server.stop()

    run(scenario())


class FlakyRecorder:
    """Records nothing; its first end_trial fails like a broken disk."""

    def __init__(self) -> None:
        self.ended: list[dict[str, Any]] = []
        self.failures = 1

    def __getattr__(self, name: str) -> Any:
        return lambda *args, **kwargs: None

    def end_trial(self, outcome: dict[str, Any], **_: Any) -> bool:
        if self.failures:
            self.failures -= 1
            raise OSError(5, "Input/output error")  # a full disk pauses instead (test_disk_full)
        self.ended.append(outcome)
        return True


@contextlib.asynccontextmanager
async def ranking_sent(recorder: Any) -> AsyncIterator[tuple[SessionRuntime, Any, str]]:
    """A one-trial session over a real socket, driven to its halt; the ranking sent once.

    Yields the runtime, the headset's socket and the ranking frame (to send again).
    """
    hub = SessionHub("test")
    runtime = SessionRuntime(
        Session(context(trials_per_block=1, clock_speed=FAST)), recorder=recorder, hub=hub
    )
    hub.add_session(runtime)
    server = StudyServer([runtime], hub, ServerConfig(token=TOKEN, port=0))
    await server.start()
    headset = ScriptedHeadset(clock_speed=FAST)
    try:
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            await receive(ws)
            await ws.send_str(json.dumps({"type": "ready"}))
            halt = (await drive(ws, headset, stop=lambda m: m["type"] == "halt"))[-1]
            await asyncio.sleep(headset.wait_before(halt))  # the hold (protocol 1.3.0)
            (ranking,) = headset.respond(halt)
            await ws.send_str(ranking)
            yield runtime, ws, ranking
    finally:
        await server.stop()


def test_a_failed_write_changes_nothing_and_the_event_can_be_sent_again() -> None:
    async def scenario() -> None:
        recorder = FlakyRecorder()
        async with ranking_sent(recorder) as (runtime, ws, ranking):
            error = await receive(ws)
            seq = json.loads(ranking)["seq"]
            assert error["code"] == "internal_error" and error["ack"] == seq - 1
            assert runtime.session.state.phase is Phase.RANKING and recorder.ended == []
            await ws.send_str(ranking)
            assert (await receive(ws))["type"] == "trial"
            assert [o["status"] for o in recorder.ended] == ["completed"]

    run(scenario())


def test_two_sessions_on_one_server_are_chosen_by_participant() -> None:
    async def scenario() -> None:
        first = context(trials_per_block=1, clock_speed=FAST, session_id="test/P001/a", number=1)
        second = context(trials_per_block=1, clock_speed=FAST, session_id="test/P002/a", number=2)
        server = await serve([first, second])
        assert (await server.hub.control("pause"))["code"] == "participant_required"
        unknown = await server.hub.control("pause", participant="P009")
        assert unknown["code"] == "unknown_participant"
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello(participant="P002"))
            assert (await receive(ws))["participant"] == "P002"
            result = await server.hub.control("pause", reason="check", participant="P002")
            assert result["ok"] is True
            assert (await receive(ws))["type"] == "paused"
        phases = {s["participant"]: s["phase"] for s in server.hub.snapshot()["sessions"]}
        assert phases == {"P001": "demographics", "P002": "paused"}
        await server.stop()

    run(scenario())


def test_a_link_that_breaks_while_sending_keeps_what_was_applied() -> None:
    class BrokenLink:
        closed = False

        async def send_str(self, text: str) -> None:
            raise ConnectionResetError("Cannot write to closing transport")

    async def scenario() -> None:
        hub = SessionHub("test")
        runtime = SessionRuntime(
            Session(context(trials_per_block=1, clock_speed=FAST)), recorder=None, hub=hub
        )
        await runtime.begin()
        runtime.connection = BrokenLink()  # type: ignore[assignment]
        headset = ScriptedHeadset(clock_speed=FAST)
        (frame,) = headset.respond({"type": "demographics_form"})
        await runtime.receive(Codec(rays=360, range_m=6.0).decode(frame), 0.0)
        assert runtime.session.state.phase is Phase.INSTRUCTIONS
        assert runtime.session.state.last_seq == 1

    run(scenario())


def test_the_server_declines_compression() -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        async with (
            aiohttp.ClientSession() as client,
            client.ws_connect(server.url, compress=15) as ws,
        ):
            assert ws.compress == 0
            await ws.send_str(hello())
            assert (await receive(ws))["type"] == "welcome"
        await server.stop()

    run(scenario())


def test_the_participant_app_is_served_beside_the_socket_and_revalidated() -> None:
    async def scenario() -> None:
        ctx = context(trials_per_block=1, clock_speed=FAST)
        server = await serve([ctx], client=add_client_routes)
        base = server.url.replace("ws://", "http://").removesuffix("/ws/headset")
        async with aiohttp.ClientSession() as client:
            async with client.get(f"{base}/client/?token={TOKEN}") as page:
                assert page.status == 200
                assert page.headers["Cache-Control"] == "no-cache"
                assert "<html" in (await page.text()).lower()
            async with client.get(f"{base}/client?token=x", allow_redirects=False) as bare:
                assert bare.status == 302 and bare.headers["Location"] == "/client/?token=x"
            async with client.get(f"{base}/client/vendor/three/three.module.js") as module:
                assert module.status == 200 and "javascript" in module.content_type
                assert module.headers["Cache-Control"] == "no-cache"
            async with client.get(f"{base}/client/../../server/app.py") as escape:
                assert escape.status in (403, 404)
        await server.stop()

    run(scenario())


class SlowRecorder:
    """Records nothing; end_trial blocks until the test releases it, like a loaded disk."""

    def __init__(self) -> None:
        import threading

        self.writing = threading.Event()
        self.release = threading.Event()

    def __getattr__(self, name: str) -> Any:
        return lambda *args, **kwargs: None

    def end_trial(self, outcome: dict[str, Any], **_: Any) -> bool:
        self.writing.set()
        assert self.release.wait(timeout=30), "the test never released the write"
        return True


def test_heartbeats_are_answered_while_a_trial_is_written() -> None:
    async def scenario() -> None:
        recorder = SlowRecorder()
        async with ranking_sent(recorder) as (_, ws, ranking):
            assert await asyncio.to_thread(recorder.writing.wait, 10)
            try:
                for beat in (1.0, 2.0):
                    await ws.send_str(json.dumps({"type": "heartbeat", "t": beat}))
                    ack = await receive(ws)
                    # Answered during the write, and its ack does not cover the ranking yet.
                    assert ack["type"] == "heartbeat_ack" and ack["t"] == beat
                    assert ack["ack"] == json.loads(ranking)["seq"] - 1
            finally:
                recorder.release.set()
            trial = await receive(ws)
            assert trial["type"] == "trial" and trial["ack"] == json.loads(ranking)["seq"]

    run(scenario())
