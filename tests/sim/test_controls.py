"""Experimenter actions during a virtual headset's session: pause, resume, repeat, skip."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from study.recording.reader import read_table
from study.server.launch import StudyInputs, confirm_consent, start_study_server
from study.sim.headset import HeadsetStats
from study.sim.headset import log as headset_log
from study.sim.study import FleetSpec, dataset_problems, run_fleet

pytestmark = pytest.mark.network


async def until_ok(hub: Any, action: str, reason: str) -> dict[str, Any]:
    """Apply an action, retrying while the session is between trials (where it is refused)."""
    for _ in range(200):
        answer: dict[str, Any] = await hub.control(action, reason=reason)
        if answer["ok"]:
            return answer
        await asyncio.sleep(0.01)
    raise AssertionError(f"{action} was never accepted: {answer}")


@contextlib.contextmanager
def headset_told(words: str) -> Iterator[asyncio.Event]:
    """An event set once the in-process virtual headset logs ``words`` (what it was told)."""
    told = asyncio.Event()

    class Listener(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if words in record.getMessage():
                told.set()

    listener, level = Listener(), headset_log.level
    headset_log.addHandler(listener)
    headset_log.setLevel(logging.INFO)
    try:
        yield told
    finally:
        headset_log.removeHandler(listener)
        headset_log.setLevel(level)


def test_pause_resume_repeat_and_skip_keep_the_dataset_whole(
    tmp_path: Path, small_study: StudyInputs
) -> None:
    folder = tmp_path / small_study.study / "P001"

    async def run() -> tuple[HeadsetStats, Any]:
        server = await start_study_server(
            small_study.study, [1], data_dir=tmp_path, inputs=small_study
        )
        await confirm_consent(server, "scripted by the test")
        spec = FleetSpec(
            url=server.url,
            token=server.token,
            participants=(1,),
            protocol_path=Path(small_study.protocol.source),
            speed=100.0,
        )
        fleet = asyncio.create_task(run_fleet(spec))
        try:
            while len(list((folder / "trials").glob("*.parquet"))) < 3:
                await asyncio.sleep(0.01)
            with headset_told("paused by the server") as paused:
                await until_ok(server.hub, "pause", "adjusting the strap")
                await asyncio.wait_for(paused.wait(), timeout=30)
            await until_ok(server.hub, "resume", "strap fixed")
            await until_ok(server.hub, "repeat", "participant looked away")
            await until_ok(server.hub, "skip", "scene did not load")
            (stats,) = await asyncio.wait_for(fleet, timeout=60)
            await server.wait_done()
            return stats, server.runtimes[0].session.ctx.plan
        finally:
            fleet.cancel()
            await server.stop()

    stats, plan = asyncio.run(run())
    assert stats.finished == "done"
    # Events already on their way when a control landed are refused, nothing else: after a
    # pause in the wrong phase, after a repeat as a stale attempt (protocol section 8).
    assert {e["code"] for e in stats.errors} <= {"wrong_state", "wrong_trial"}
    assert dataset_problems(folder, plan) == []
    statuses = [t["status"] for t in read_table(folder, "trials").to_pylist()]
    assert statuses.count("repeated") == 1 and statuses.count("skipped") == 1
