"""``xvr headset-sim`` against a real server running in a background thread."""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from study.cli import main
from study.server.launch import StudyInputs, confirm_consent, plan_for, start_study_server
from study.sim.study import dataset_problems

pytestmark = pytest.mark.network


@dataclass
class Served:
    """The server (waiting for consent) and the event loop it runs on."""

    server: Any
    loop: asyncio.AbstractEventLoop

    @property
    def url(self) -> str:
        return str(self.server.url)

    def confirm_consent_once(self, ready: Callable[[], bool]) -> None:
        """Confirm consent as soon as ``ready()`` holds (checked every 10 ms, no fixed wait)."""

        async def later() -> None:
            while not ready():
                await asyncio.sleep(0.01)
            await confirm_consent(self.server, "scripted by the test")

        asyncio.run_coroutine_threadsafe(later(), self.loop)


@pytest.fixture
def served(tmp_path: Path, small_study: StudyInputs) -> Iterator[Served]:
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    start = start_study_server(
        small_study.study, [1], data_dir=tmp_path, inputs=small_study, port=0
    )
    server = asyncio.run_coroutine_threadsafe(start, loop).result(timeout=30)
    try:
        yield Served(server, loop)
    finally:
        asyncio.run_coroutine_threadsafe(server.stop(), loop).result(timeout=30)
        for runtime in server.runtimes:
            if runtime.recorder is not None and runtime.finished is None:
                runtime.recorder.close()
        loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout=10)


def test_headset_sim_waits_for_consent_then_plays_a_whole_session(
    served: Served,
    tmp_path: Path,
    small_study: StudyInputs,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    token = served.server.token
    args = ["headset-sim", "--url", served.url, "--token", token, "--participant", "P001"]
    paused = "paused by the server: waiting for the experimenter to confirm consent"
    # the experimenter, once the headset shows the consent pause
    served.confirm_consent_once(lambda: any(paused in r.getMessage() for r in caplog.records))
    with caplog.at_level(logging.INFO, logger="study.sim.headset"):
        assert main([*args, "--speed", "inf", "--seed", "4"]) == 0
    assert "paused by the server: waiting for the experimenter to confirm consent" in caplog.text
    assert "session done" in capsys.readouterr().out
    folder = tmp_path / small_study.study / "P001"
    assert dataset_problems(folder, plan_for(small_study, 1)) == []


def test_headset_sim_with_a_wrong_token_says_so(
    served: Served, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["headset-sim", "--url", served.url, "--token", "wrong"]) == 2
    assert "bad_token" in capsys.readouterr().err


def test_headset_sim_refuses_a_malformed_participant_before_connecting(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["headset-sim", "--url", "ws://127.0.0.1:9/ws/headset", "--token", "t"]
    assert main([*args, "--participant", "x7"]) == 2
    assert "participant 'x7' is not like P007 or 7" in capsys.readouterr().err
