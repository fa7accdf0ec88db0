"""The console on a lab laptop (1366 x 800) during a live session, against the real server.

What the experimenter must see during a trial fits that screen without
scrolling, the trial counter, elapsed time and expected end are shown, and the
event log keeps every control, error and reconnect the participant's recorded
event log has. The server is ``xvr serve``'s, the headset the virtual one
(``study.sim``), dropping its link now and then.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import pytest

from study.recording.reader import read_table
from study.sansio.codec import ErrorCode, ProtocolViolation
from study.sansio.plan import trial_id
from tests.console.conftest import LiveStudy, scaled
from tests.console.test_live_session import pause_in_a_trial, wait_for

pytestmark = [pytest.mark.network, pytest.mark.slow]

LAPTOP = {"width": 1366, "height": 800}
MUST_SEE = (
    "#scene-canvas", "#phase-title", "#progress-trial", "#progress-elapsed", "#progress-end",
    "#ranking-card", "#ranking-tau", "#tau-card", "#log-card", "#btn-resume", "#btn-repeat",
    "#btn-skip", "#btn-abort", "#headset-status",
)  # fmt: skip
"""What an experimenter needs during a live trial (here a paused one: Resume is shown)."""


def inject_error(study: LiveStudy, text: str) -> None:
    """A frame the server refuses, through the path a garbled headset frame takes."""
    violation = ProtocolViolation(ErrorCode.MALFORMED_JSON, text)
    study.loop_thread.call(study.runtime.receive(violation, time.perf_counter()))


def position_of(study: LiveStudy, trial: str) -> int:
    """The trial's place in the whole session (training first), from the participant's plan."""
    plan = study.runtime.session.ctx.plan
    return next(i for i, t in enumerate(plan.trials, start=1) if t.trial_id == trial)


def log_count(page: Any, kind: str, text: str = "") -> int:
    items = page.locator(f"#event-log li[data-kind='{kind}']")
    if text:
        items = items.filter(has_text=text)
    return int(items.count())


def test_a_live_trial_fits_a_laptop_and_the_log_keeps_every_control_error_and_reconnect(
    live_study: LiveStudy, page: Any, artifacts_dir: Path
) -> None:
    study = live_study
    page.set_viewport_size(LAPTOP)
    page.goto(study.page_url)
    page.wait_for_selector("#btn-consent:not([hidden])")
    before = "confirm consent; the headset can connect before or after"
    assert page.inner_text("#phase-detail") == before
    headset = study.start_headset(speed=80.0, drop_rate=0.02)
    paired = "headset sim-001 connected; confirm consent to begin"  # not "then pair the headset"
    page.wait_for_function(f"document.querySelector('#phase-detail').textContent === '{paired}'")
    page.click("#btn-consent")
    inject_error(study, "test: a frame the headset garbled")
    refused = study.loop_thread.call(study.server.hub.control("resume"))  # not paused: refused
    assert not refused["ok"]
    page.fill("#note-input", "participant adjusted the headset strap")
    page.click("#btn-note")
    page.wait_for_selector("#control-feedback.ok")

    # Block 2: training and block 1 are ranked, so every card has something to show.
    wait_for(lambda: study.session_snapshot().get("block") == 2, timeout=60, what="block 2")
    held = pause_in_a_trial(page, study)
    inject_error(study, "test: another garbled frame, while paused")
    position = position_of(study, held["trial_id"])
    total = len(study.runtime.session.ctx.plan.trials)
    page.wait_for_function(
        "document.querySelector('#progress-trial').textContent.startsWith('trial ')"
    )
    assert page.inner_text("#progress-trial") == f"trial {position} of {total}"
    assert re.fullmatch(r"elapsed \d+:\d\d", page.inner_text("#progress-elapsed"))
    end = page.inner_text("#progress-end")
    assert re.fullmatch(r"expected end \d\d:\d\d:\d\d \((in \d+ (min|s)|any moment)\)", end), end
    assert page.locator("#ranking-table tbody tr").count() > 0
    assert page.inner_text("#ranking-tau") != "–"
    assert page.locator("#tau-table tbody tr").count() == 4
    # Everything needed is inside the window, and the page itself does not scroll.
    for selector in MUST_SEE:
        box = page.locator(selector).bounding_box()
        assert box is not None, f"{selector} is not shown"
        inside = (
            box["x"] >= 0 and box["y"] >= 0
            and box["x"] + box["width"] <= LAPTOP["width"]
            and box["y"] + box["height"] <= LAPTOP["height"]
        )  # fmt: skip
        assert inside, f"{selector} at {box} is outside the 1366 x 800 window"
    scroll = page.evaluate("[document.documentElement.scrollHeight, window.innerHeight]")
    assert scroll[0] <= scroll[1], f"the page scrolls: {scroll}"
    page.screenshot(path=str(artifacts_dir / "console_laptop_1366x800.png"))
    page.click("#btn-resume")

    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session complete'",
        timeout=scaled(60) * 1000,
    )
    stats = headset.result(timeout=scaled(30))
    assert stats.finished == "done" and stats.connections > 1, stats  # it did reconnect
    # After the end the headset goes; its last disconnect comes after the recording closed.
    wait_for(lambda: not study.session_snapshot()["connected"], what="the headset gone")
    wait_for(
        lambda: (
            log_count(page, "connection", "disconnected")
            == log_count(page, "connection", "connected (")
            and log_count(page, "connection") > 0
        ),
        what="the last disconnect on the page",
    )
    page.screenshot(path=str(artifacts_dir / "console_laptop_done.png"))

    study.loop_thread.call(study.server.stop())  # flush and close the recorder
    events = read_table(study.data_dir / "consoletest" / "P001", "events").to_pylist()
    kinds = [e["kind"] for e in events]
    links = [json.loads(e["payload"])["connected"] for e in events if e["kind"] == "connection"]
    assert kinds.count("rejected") >= 2  # ours, and any the pause caused
    assert log_count(page, "control") == kinds.count("control") + kinds.count("control_refused")
    assert log_count(page, "error") == kinds.count("rejected")
    assert log_count(page, "connection", "connected (") == links.count(True) == stats.connections
    assert log_count(page, "connection", "disconnected") == links.count(False) + 1
    scored = [e for e in events if (e["source"], e["kind"]) == ("server", "ranking")]
    assert log_count(page, "progress", "ranked") == len(scored)
    assert page.inner_text("#progress-trial") == f"{total} of {total} trials done"
    assert trial_id("study", 4, 2, total - 2) in page.inner_text("#event-log")
