"""Protocol 1.3.0 over a real socket: takeover approval, clock speed, what ran the session.

Before 1.3.0 a second device's hello took the running session over and the
participant's headset was refused ``replaced``, with nothing shown or logged.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from study.recording.reader import read_table
from study.recording.schema import read_session
from tests.server.helpers import context, hello
from tests.server.test_app import FAST, receive, run, serve

pytestmark = pytest.mark.network

CLIENT = {"mode": "desktop", "user_agent": "Mozilla/5.0 (pytest) HeadlessChrome/131"}


async def next_of(queue: Any, kind: str, event: str | None = None) -> dict[str, Any]:
    """The next hub event of ``kind`` (and ``event``), skipping the others."""
    while True:
        item = await queue.get()
        if item["kind"] == kind and (event is None or item.get("event") == event):
            return dict(item)


def test_a_second_device_is_refused_until_the_experimenter_allows_it(tmp_path: Path) -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)], data_dir=tmp_path)
        events = server.hub.subscribe()
        async with aiohttp.ClientSession() as client:
            participant = await client.ws_connect(server.url)
            await participant.send_str(hello(device_id="quest-a", client=CLIENT))
            welcome = await receive(participant)
            assert welcome["type"] == "welcome" and welcome["clock_speed"] == FAST
            stranger = await client.ws_connect(server.url)
            await stranger.send_str(hello(device_id="quest-b"))
            refused = await receive(stranger)
            assert refused["code"] == "device_busy" and "quest-a" in refused["reason"]
            assert "console" in refused["reason"]
            closed = await stranger.receive(timeout=10)
            assert closed.type is aiohttp.WSMsgType.CLOSE and closed.data == 4008
            request = await next_of(events, "takeover", "takeover_refused")
            assert (request["device_id"], request["connected_device_id"]) == ("quest-b", "quest-a")
            assert server.runtimes[0].snapshot()["takeover_request"]["device_id"] == "quest-b"
            # the participant's headset kept its session
            await participant.send_str(json.dumps({"type": "ready"}))
            assert (await receive(participant))["type"] == "demographics_form"
            assert not participant.closed and server.runtimes[0].device_id == "quest-a"
            answer = await server.hub.control("allow_takeover")
            assert answer["ok"] is True
            assert (await server.hub.control("allow_takeover"))["code"] == "no_takeover_request"
            again = await client.ws_connect(server.url)
            await again.send_str(hello(device_id="quest-b", session_id=welcome["session_id"]))
            assert (await receive(again))["type"] == "welcome"
            replaced = await receive(participant)
            while replaced["type"] != "refused":
                replaced = await receive(participant)
            assert replaced["code"] == "replaced"
            took = await next_of(events, "takeover", "takeover")
            assert took["previous_device_id"] == "quest-a" and took["allowed_by"] == "console"
            # an approval is used once: a third device is refused again
            third = await client.ws_connect(server.url)
            await third.send_str(hello(device_id="quest-c"))
            assert (await receive(third))["code"] == "device_busy"
            for ws in (participant, again, third, stranger):
                await ws.close()
        await server.stop()

    run(scenario())
    events = read_table(tmp_path / "test" / "P001", "events").to_pylist()
    kinds = [e["kind"] for e in events]
    assert kinds.count("takeover_refused") == 2 and "takeover_allowed" in kinds
    assert "takeover" in kinds
    hellos = [json.loads(e["payload"]) for e in events if e["kind"] == "hello"]
    assert [h["device_id"] for h in hellos] == ["quest-a", "quest-b"]
    assert hellos[0]["client"] == CLIENT and hellos[1]["client"] is None
    session = read_session(tmp_path / "test" / "P001")
    assert [h["device_id"] for h in session["headsets"]] == ["quest-a", "quest-b"]
    assert session["headsets"][0]["client"] == CLIENT


def test_another_device_may_join_when_no_headset_is_connected_and_it_is_logged() -> None:
    async def scenario() -> None:
        server = await serve([context(trials_per_block=1, clock_speed=FAST)])
        events = server.hub.subscribe()
        async with aiohttp.ClientSession() as client:
            first = await client.ws_connect(server.url)
            await first.send_str(hello(device_id="quest-a"))
            await receive(first)
            await first.close()
            await next_of(events, "connection")  # connected
            gone = await next_of(events, "connection")
            assert gone["connected"] is False
            second = await client.ws_connect(server.url)
            await second.send_str(hello(device_id="quest-b"))
            assert (await receive(second))["type"] == "welcome"
            took = await next_of(events, "takeover", "takeover")
            assert took["previous_device_id"] == "quest-a" and took["allowed_by"] is None
            note = await next_of(events, "log")
            assert "quest-b" in note["message"] and "quest-a" in note["message"]
            # the same device reconnecting takes over its own session at once
            same = await client.ws_connect(server.url)
            await same.send_str(hello(device_id="quest-b"))
            assert (await receive(same))["type"] == "welcome"
            assert (await receive(second))["code"] == "replaced"
            await same.close()
            await second.close()
        await server.stop()

    run(scenario())
