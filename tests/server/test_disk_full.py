"""A full recording disk pauses the session, alerts the console and loses nothing acknowledged.

The test mounts a 4 MiB tmpfs of its own (root only), records a real session
on it, fills the rest of it with a ballast file mid-session, and frees it
again before resuming from the console.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import json
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from study.recording.durable import read_json_lines
from study.recording.folders import example_info
from study.recording.reader import read_table
from study.recording.writer import SessionRecorder
from study.sansio.handshake import ServerConfig
from study.sansio.session import Session
from study.server.app import StudyServer
from study.server.hub import SessionHub
from study.server.runtime import SessionRuntime
from tests.server.helpers import TOKEN, ScriptedHeadset, context, hello
from tests.server.test_app import FAST, receive, run

pytestmark = [pytest.mark.network, pytest.mark.subprocess]


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 4 MiB tmpfs mounted for this test (skipped where mounting is not allowed)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


async def wait_out_the_hold(headset: ScriptedHeadset, message: dict[str, Any]) -> None:
    hold = headset.wait_before(message)
    if hold:
        await asyncio.sleep(hold)  # the protocol's hold (a requirement, not a timing assertion)


def fill(disk: Path) -> Path:
    """Fill the disk to the last byte with a ballast file; return it."""
    ballast = disk / "ballast"
    chunk = b"\0" * 65_536
    with open(ballast, "wb", buffering=0) as handle:
        with contextlib.suppress(OSError):
            while True:
                handle.write(chunk)
        with contextlib.suppress(OSError):
            while True:
                handle.write(b"\0")
    with pytest.raises(OSError) as full:
        (disk / "probe").write_bytes(b"x")
    assert full.value.errno == errno.ENOSPC
    return ballast


def test_a_full_disk_pauses_the_session_and_loses_nothing_acknowledged(small_disk: Path) -> None:
    async def scenario() -> None:
        hub = SessionHub("test")
        notices = hub.subscribe()
        ctx = context(trials_per_block=1, clock_speed=FAST)
        recorder = SessionRecorder.open(small_disk, "test", "P001", info=example_info())
        runtime = SessionRuntime(Session(ctx), recorder=recorder, hub=hub)
        hub.add_session(runtime)
        server = StudyServer([runtime], hub, ServerConfig(token=TOKEN, port=0))
        await server.start()
        headset = ScriptedHeadset(clock_speed=FAST)
        sent: list[dict[str, Any]] = []
        trials_seen = 0
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            await receive(ws)
            await ws.send_str(json.dumps({"type": "ready"}))
            ballast: Path | None = None
            paused: dict[str, Any] | None = None
            while paused is None:
                message = await receive(ws)
                if message["type"] == "trial":
                    trials_seen += 1
                    if trials_seen == 3:  # two trials recorded: now the disk fills up
                        ballast = fill(small_disk)
                if message["type"] == "paused" and message.get("reason_code") == "disk_full":
                    paused = message
                    break
                await wait_out_the_hold(headset, message)
                for frame in headset.respond(message):
                    sent.append(json.loads(frame))
                    await ws.send_str(frame)
            assert ballast is not None and "disk is full" in paused["reason"]
            acked = paused["ack"]
            assert acked < headset.seq  # the event that found the disk full is not acknowledged

            # Heartbeats are still answered, the headset's events are held, not applied.
            await ws.send_str(json.dumps({"type": "heartbeat", "t": 1.0}))
            beat = await receive(ws)
            assert beat["type"] == "heartbeat_ack" and beat["ack"] == acked
            snapshot = runtime.snapshot()
            assert snapshot["disk_full"] and snapshot["phase"] == "paused"

            # The console was alerted.
            seen = []
            while not any(e.get("code") == "disk_full" for e in seen):
                seen.append(await asyncio.wait_for(notices.get(), timeout=10))
            alert = next(e for e in seen if e.get("code") == "disk_full")
            assert alert["kind"] == "log" and alert["level"] == "error"
            assert "Resume" in alert["message"]

            # Everything acknowledged is on disk and readable, the log has no torn line.
            folder = small_disk / "test" / "P001"
            lines = list(read_json_lines(folder / "events.jsonl"))
            logged = {int(r["key"].rsplit(":", 1)[1]) for r in lines if r.get("key")}
            acknowledged = [e for e in sent if e["seq"] <= acked]
            assert {e["seq"] for e in acknowledged if e["type"] != "state"} <= logged
            trials = read_table(folder, "trials").to_pylist()
            ranked = [e for e in acknowledged if e["type"] == "ranking"]
            assert len(ranked) >= 2 and len(trials) == len(ranked)
            assert {t["status"] for t in trials} == {"completed"}
            assert (folder / "events.jsonl").read_bytes().endswith(b"\n")

            # Still full: resume is refused with the reason; then room again: it goes on.
            refused = await hub.control("resume")
            assert not refused["ok"] and refused["code"] == "disk_full"
            ballast.unlink()
            resumed = await hub.control("resume")
            assert resumed["ok"], resumed  # the held answer (the drive) comes by itself
            while True:
                message = await receive(ws)
                if message["type"] == "done":
                    break
                await wait_out_the_hold(headset, message)
                for frame in headset.respond(message):
                    await ws.send_str(frame)
        await server.stop()

        trials = read_table(folder, "trials").to_pylist()
        assert sorted(t["status"] for t in trials) == ["completed"] * len(ctx.plan.trials)
        lines = list(read_json_lines(folder / "events.jsonl"))
        keys = [r["key"] for r in lines if r.get("key")]
        assert len(keys) == len(set(keys))  # every event once, none lost, none twice
        assert [int(r["seq"]) for r in lines] == list(range(len(lines)))
        assert any(r["kind"] == "disk_full" for r in lines)
        assert os.path.getsize(folder / "events.jsonl") > 0

    run(scenario())
