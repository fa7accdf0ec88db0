"""``xvr serve``'s status line: a waiting headset keeps one line, not one per knock.

Before it, every knock of a headset waiting for its session (refused
``not_started`` every 2 s) logged two lines ("connected from", "refused"), so
within a minute the console's address and the pairing token printed at start
had scrolled off the experimenter's screen.
"""

from __future__ import annotations

import asyncio
import io
import json
import logging
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from study.server.launch import start_lobby_server
from study.server.status_line import (
    CLEAR_LINE,
    HeadsetStatus,
    StatusLine,
    StatusLogHandler,
    follow,
)
from tests.fixtures import reduced_protocol, synthetic_inputs
from tests.server.helpers import TOKEN, hello

KNOCK = {"kind": "headset_waiting", "participant": None, "device_id": "quest-a"}
LINKED = {"kind": "connection", "participant": "P001", "connected": True, "device_id": "quest-a"}


def shown(events: list[dict[str, Any]], *, in_place: bool) -> str:
    """What the status line writes for ``events``, one after the other."""
    stream = io.StringIO()
    line = StatusLine(stream, in_place=in_place, width=lambda: 200, clock=lambda: "09:41:02")
    status = HeadsetStatus()
    for event in events:
        if status.apply(event, line.clock()):
            line.show(status.status())
    return stream.getvalue()


def test_off_a_terminal_a_line_is_written_only_when_the_status_changes() -> None:
    text = shown([KNOCK] * 12 + [LINKED] + [{"kind": "heartbeat"}] * 5, in_place=False)
    assert text.splitlines() == [
        "09:41:02 status: headset quest-a waits for a session: start one in the console "
        "(1 try, last at 09:41:02)",
        "09:41:02 status: P001: headset quest-a connected",
    ]


def test_on_a_terminal_the_line_is_rewritten_in_place_with_log_lines_above_it() -> None:
    stream = io.StringIO()
    line = StatusLine(stream, in_place=True, width=lambda: 80, clock=lambda: "09:41:02")
    log = logging.getLogger("tests.status_line")
    handler = StatusLogHandler(line)
    log.addHandler(handler)
    try:
        status = HeadsetStatus()
        for _ in range(3):
            status.apply(KNOCK, line.clock())
            line.show(status.status())
        log.warning("something worth a line")
        line.close()
    finally:
        log.removeHandler(handler)
    text = stream.getvalue()
    draws = text.split(CLEAR_LINE)[1:]
    assert len(draws) == 4 and all(len(d.split("\n")[-1]) < 80 for d in draws)  # fits one row
    assert draws[2].startswith("status: headset quest-a waits") and "\n" not in draws[2]
    # the log line goes above; the status, cut to the terminal's width, is drawn again below it
    logged, redrawn = draws[3].split("\n", 1)
    assert logged == "something worth a line"
    assert redrawn.startswith("status: headset quest-a waits") and redrawn.endswith("…\n")


def test_a_headset_asking_for_a_running_session_and_a_drop_are_said() -> None:
    refused = {"kind": "takeover", "event": "takeover_refused", "participant": "P001",
               "device_id": "quest-b", "connected_device_id": "quest-a"}  # fmt: skip
    dropped = {**LINKED, "connected": False}
    lines = shown([LINKED, refused, refused, dropped], in_place=False).splitlines()
    assert lines[1].endswith(
        "P001: headset quest-a connected; headset quest-b asks for P001's session: Allow it "
        "in the console, or ignore it (1 try, last at 09:41:02)"
    )
    assert "quest-a disconnected, waiting for it to come back" in lines[2] and len(lines) == 3


@pytest.mark.network
def test_a_headset_knocking_before_the_start_leaves_one_line_in_the_log(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """xvr serve's log (its handler, off a terminal) while a headset knocks six times, then
    connects once the session is started."""
    inputs = synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=1), study="waits")
    (tmp_path / "ledger").mkdir()
    stream = io.StringIO()
    line = StatusLine(stream, in_place=False)
    handler = StatusLogHandler(line)
    server_log = logging.getLogger("study.server")
    caplog.set_level(logging.INFO, logger="study.server")

    async def knock(url: str) -> dict[str, Any]:
        async with aiohttp.ClientSession() as client, client.ws_connect(url) as ws:
            await ws.send_str(hello(device_id="quest-a"))
            return dict(json.loads((await ws.receive(timeout=30)).data))

    async def scenario() -> None:
        server = await start_lobby_server(
            inputs, data_dir=tmp_path / "raw", ledger_dir=tmp_path / "ledger", token=TOKEN
        )
        following = asyncio.create_task(follow(server.hub, line))
        server_log.addHandler(handler)
        try:
            for _ in range(6):
                assert (await knock(server.url))["code"] == "not_started"
            assert (await server.hub.setup("start", study="waits"))["ok"]
            async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
                await ws.send_str(hello(device_id="quest-a"))
                assert json.loads((await ws.receive(timeout=30)).data)["type"] == "welcome"
                async with asyncio.timeout(30):
                    while "P001: headset quest-a connected" not in stream.getvalue():
                        await asyncio.sleep(0.01)
        finally:
            server_log.removeHandler(handler)
            following.cancel()
            await server.stop()

    asyncio.run(scenario())
    lines = stream.getvalue().splitlines()
    waiting = [s for s in lines if "waits for a session" in s]
    assert len(waiting) == 1, lines  # not one (or two) per knock
    assert not [s for s in lines if "refused" in s or "connected from" in s], lines
    (welcomed,) = [s for s in lines if "hello from quest-a" in s]
    assert "at 127.0.0.1" in welcomed  # the peer's address, once, in the hello line
