"""Over a real socket: the session secret, takeover approval, clock speed, what ran the session.

Before 1.3.0 a second device's hello took the running session over and the
participant's headset was refused ``replaced``, with nothing shown or logged;
before 1.4.0 a device that copied the connected device's id from the
``device_busy`` reason, or knocked during a link blip, or knocked last before
the experimenter pressed Allow, got the session without the experimenter
choosing it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from study.recording.reader import read_table
from study.recording.schema import read_session
from tests.console.wire_schemas import check_event
from tests.server.helpers import context, hello
from tests.server.test_app import FAST, receive, run, serve

pytestmark = pytest.mark.network

CLIENT = {"mode": "desktop", "user_agent": "Mozilla/5.0 (pytest) HeadlessChrome/131"}


async def next_of(queue: Any, kind: str, event: str | None = None) -> dict[str, Any]:
    """The next hub event of ``kind`` (and ``event``), skipping the others; every event taken
    is checked against its console schema (``protocols/schemas/console/events/``)."""
    while True:
        item = await queue.get()
        check_event(item)
        if item["kind"] == kind and (event is None or item.get("event") == event):
            return dict(item)


def test_a_second_device_is_refused_until_the_experimenter_allows_that_device(
    tmp_path: Path,
) -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)], data_dir=tmp_path)
        events = server.hub.subscribe()
        async with aiohttp.ClientSession() as client:
            participant = await client.ws_connect(server.url)
            await participant.send_str(hello(device_id="quest-a", client=CLIENT))
            welcome = await receive(participant)
            assert welcome["type"] == "welcome" and welcome["clock_speed"] == FAST
            secret = welcome["session_secret"]
            stranger = await client.ws_connect(server.url)
            await stranger.send_str(hello(device_id="quest-b"))
            refused = await receive(stranger)
            assert refused["code"] == "device_busy" and "console" in refused["reason"]
            assert "quest-a" not in refused["reason"]  # device ids are never echoed
            closed = await stranger.receive(timeout=10)
            assert closed.type is aiohttp.WSMsgType.CLOSE and closed.data == 4008
            request = await next_of(events, "takeover", "takeover_refused")
            assert (request["device_id"], request["connected_device_id"]) == ("quest-b", "quest-a")
            assert server.runtimes[0].snapshot()["takeover_request"]["device_id"] == "quest-b"
            # knowing the connected device's id and the session id is not enough
            spoof = await client.ws_connect(server.url)
            await spoof.send_str(hello(device_id="quest-a", session_id=welcome["session_id"]))
            assert (await receive(spoof))["code"] == "device_busy"
            # the participant's headset kept its session
            await participant.send_str(json.dumps({"type": "ready"}))
            assert (await receive(participant))["type"] == "demographics_form"
            assert not participant.closed and server.runtimes[0].device_id == "quest-a"
            # Allow names the device the experimenter picked, not whoever knocked last
            unnamed = await server.hub.control("allow_takeover")
            assert unnamed["ok"] is False and "quest-b" in unnamed["reason"]
            answer = await server.hub.control("allow_takeover", device_id="quest-b")
            assert answer["ok"] is True
            again_allowed = await server.hub.control("allow_takeover", device_id="quest-b")
            assert again_allowed["code"] == "no_takeover_request"
            late = await client.ws_connect(server.url)
            await late.send_str(hello(device_id="quest-c"))
            assert (await receive(late))["code"] == "device_busy"  # the approval is not its
            again = await client.ws_connect(server.url)
            await again.send_str(hello(device_id="quest-b", session_id=welcome["session_id"]))
            taken = await receive(again)
            assert taken["type"] == "welcome" and taken["session_secret"] != secret
            replaced = await receive(participant)
            while replaced["type"] != "refused":
                replaced = await receive(participant)
            assert replaced["code"] == "replaced"
            took = await next_of(events, "takeover", "takeover")  # its schema names all it says
            assert took["previous_device_id"] == "quest-a" and took["allowed_by"] == "console"
            assert took["connection_id"] == server.runtimes[0].connection_id
            # the old secret no longer opens the session; an approval is used once
            back = await client.ws_connect(server.url)
            await back.send_str(hello(device_id="quest-a", session_secret=secret))
            assert (await receive(back))["code"] == "device_busy"
            third = await client.ws_connect(server.url)
            await third.send_str(hello(device_id="quest-c"))
            assert (await receive(third))["code"] == "device_busy"
            for ws in (participant, again, third, stranger, spoof, late, back):
                await ws.close()
        await server.stop()

    run(scenario())
    events = read_table(tmp_path / "test" / "P001", "events").to_pylist()
    kinds = [e["kind"] for e in events]
    assert kinds.count("takeover_refused") == 5 and "takeover_allowed" in kinds
    assert "takeover" in kinds
    hellos = [json.loads(e["payload"]) for e in events if e["kind"] == "hello"]
    assert [h["device_id"] for h in hellos] == ["quest-a", "quest-b"]
    assert hellos[0]["client"] == CLIENT and hellos[1]["client"] is None
    session = read_session(tmp_path / "test" / "P001")
    assert [h["device_id"] for h in session["headsets"]] == ["quest-a", "quest-b"]
    assert session["headsets"][0]["client"] == CLIENT
    recorded = (tmp_path / "test" / "P001" / "session.json").read_text() + repr(events)
    assert "secret" not in recorded  # the session secret is shown nowhere


def test_after_a_drop_the_session_waits_for_its_own_headset() -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        clock = [1000.0]
        server.endpoint.now = lambda: clock[0]
        events = server.hub.subscribe()
        async with aiohttp.ClientSession() as client:
            first = await client.ws_connect(server.url)
            await first.send_str(hello(device_id="quest-a"))
            welcome = await receive(first)
            await first.close()
            await next_of(events, "connection")  # connected
            gone = await next_of(events, "connection")
            assert gone["connected"] is False
            # another device knocking while the participant's headset is away is refused
            stranger = await client.ws_connect(server.url)
            await stranger.send_str(hello(device_id="quest-b"))
            assert (await receive(stranger))["code"] == "device_busy"
            # long after the drop, the own headset comes back with its secret
            clock[0] += 3600.0
            own = await client.ws_connect(server.url)
            await own.send_str(
                hello(
                    device_id="quest-a",
                    session_id=welcome["session_id"],
                    session_secret=welcome["session_secret"],
                )
            )
            back = await receive(own)
            assert back["type"] == "welcome" and back["resumed"] is True
            assert back["session_secret"] == welcome["session_secret"]
            # and its newer connection replaces a half-open one at once
            newer = await client.ws_connect(server.url)
            await newer.send_str(hello(device_id="quest-a", session_secret=back["session_secret"]))
            assert (await receive(newer))["type"] == "welcome"
            assert (await receive(own))["code"] == "replaced"
            for ws in (stranger, own, newer):
                await ws.close()
        await server.stop()

    run(scenario())


def test_refused_knocks_are_counted_after_the_first_twenty(tmp_path: Path) -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)], data_dir=tmp_path)
        async with aiohttp.ClientSession() as client:
            participant = await client.ws_connect(server.url)
            await participant.send_str(hello(device_id="quest-a"))
            await receive(participant)
            for knock in range(25):
                async with client.ws_connect(server.url) as stranger:
                    await stranger.send_str(hello(device_id=f"stranger-{knock % 3}"))
                    assert (await receive(stranger))["code"] == "device_busy"
            answer = await server.hub.control("abort", reason="pytest: end after the knocks")
            assert answer["ok"] is True
            await participant.close()
        await server.stop()

    run(scenario())
    events = read_table(tmp_path / "test" / "P001", "events").to_pylist()
    kinds = [e["kind"] for e in events]
    assert kinds.count("takeover_refused") == 20
    counts = [json.loads(e["payload"]) for e in events if e["kind"] == "rejected_counts"]
    assert counts and counts[-1]["totals"]["device_busy"] == 25
