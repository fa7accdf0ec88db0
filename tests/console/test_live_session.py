"""The console against the real study server with a virtual headset, in headless Chromium.

The server is ``xvr serve``'s (``study.server.launch.start_study_server``), so
the console is mounted exactly as in a lab session; the virtual headset
(``study.sim``) plays the Quest app over the real protocol, faster than real
time. What the page shows is checked against the recorded data.
"""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from study.recording.reader import read_table
from tests.console.conftest import RECORD_PHASES, LiveStudy, machine_load, scaled

pytestmark = [pytest.mark.network, pytest.mark.slow]

REASON = "participant looked away during the drive"
SKIP_REASON = "scenario did not load on the headset"


def wait_for(predicate: Any, timeout: float = 20.0, what: str = "condition") -> None:
    """Wait until ``predicate()``; give up after ``timeout`` s on an idle machine, longer on a
    busy one (:func:`~tests.console.conftest.scaled`)."""
    limit = scaled(timeout)
    deadline = time.monotonic() + limit
    while not predicate():
        assert time.monotonic() < deadline, (
            f"{what} not reached within {limit:.0f} s ({timeout} s scaled to a load of "
            f"{machine_load():.1f} per core)"
        )
        time.sleep(0.02)


def pause_in_a_trial(page: Any, live_study: LiveStudy, avoid: str = "") -> dict[str, Any]:
    """Pause (as the experimenter would) until the pause holds a trial other than ``avoid``."""
    for _ in range(10):
        wait_for(
            lambda: live_study.session_snapshot().get("trial_id") not in (None, avoid),
            what="a trial to pause in",
        )
        page.click("#btn-pause")
        page.wait_for_selector("#paused-banner:not([hidden])")
        held = live_study.session_snapshot()
        if held.get("attempt") is not None and held.get("trial_id") != avoid:
            return held
        page.click("#btn-resume")  # a questionnaire, or the trial to avoid
        page.wait_for_selector("#paused-banner", state="hidden")
    raise AssertionError("could not pause during a trial")


def phase_text(page: Any) -> str:
    return f"{page.inner_text('#phase-title')} | {page.inner_text('#phase-detail')}"


def test_a_live_session_seen_and_steered_from_the_console(
    live_study: LiveStudy, page: Any, browser_context: Any, artifacts_dir: Path
) -> None:
    page.goto(live_study.page_url)
    # The session waits for consent: nothing is shown to the participant before it.
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Before the session'"
    )
    assert live_study.session_snapshot()["phase"] == "consent"
    page.screenshot(path=str(artifacts_dir / "console_consent.png"), full_page=True)
    assert page.is_disabled("#btn-pause")  # the session has not begun
    page.click("#btn-consent")
    page.wait_for_function("document.querySelector('#phase-title').textContent === 'Demographics'")
    assert page.inner_text("#consent-state") == "consent confirmed"
    assert page.is_hidden("#btn-consent")
    assert page.inner_text("#participant-id") == "participant P001"
    assert page.locator("#order-table tbody tr").count() == 5  # training + 4 blocks
    assert "headset not connected" in page.inner_text("#headset-status")
    assert page.inner_text("#fact-token") == live_study.server.token
    assert page.inner_text("#fact-data").endswith("consoletest/P001")
    second = browser_context.new_page()  # a second console, closed mid-session
    second.goto(live_study.page_url)

    page.evaluate(RECORD_PHASES)  # every title and detail, the moment the page draws it
    headset = live_study.start_headset(speed=80.0)
    seen: list[str] = []

    def watch(until: str) -> None:
        def reached() -> bool:
            text = phase_text(page)
            if not seen or seen[-1] != text:
                seen.append(text)
            return until in text

        wait_for(reached, what=repr(until))

    watch("Block 1 of 4")
    assert "headset connected" in page.inner_text("#headset-status")
    # the headset reports its heartbeat round trip, which the top bar shows in ms
    wait_for(lambda: re.fullmatch(r"RTT [0-9.]+ ms", page.inner_text("#latency")), what="RTT")
    block_1 = live_study.session_snapshot()["condition"]

    # Pause holds the session: the headset's next trial does not start until resume. Shown
    # after round trips, not after a sleep: the server answers two more heartbeats of the
    # headset, still linked and heard from since "paused" went out, and has not moved on.
    page.click("#btn-pause")
    page.wait_for_selector("#paused-banner:not([hidden])")
    held = live_study.session_snapshot()
    assert held["phase"] == "paused"
    live_study.heartbeats_answered(2)
    still = live_study.session_snapshot()
    assert (still["phase"], still.get("trial_id"), still["completed_trials"]) == (
        "paused", held.get("trial_id"), held["completed_trials"]
    )  # fmt: skip
    second.close()
    page.click("#btn-resume")
    page.wait_for_selector("#paused-banner", state="hidden")
    wait_for(lambda: live_study.session_snapshot()["completed_trials"] > held["completed_trials"])

    # Repeat needs a reason, records it and presents the same trial again as attempt 2.
    watch("Block 2 of 4")
    repeated = pause_in_a_trial(page, live_study)  # so the repeat lands on a trial
    assert repeated["attempt"] == 1
    page.click("#btn-repeat")
    assert "reason is required" in page.inner_text("#control-feedback")
    page.fill("#reason-input", REASON)
    page.click("#btn-repeat")
    page.wait_for_selector("#control-feedback.ok")
    page.wait_for_function(
        "document.querySelector('#scenario-label').textContent.includes('attempt 2')"
    )
    again = live_study.session_snapshot()
    assert (again["trial_id"], again["attempt"]) == (repeated["trial_id"], 2)
    assert REASON in page.inner_text("#event-log")
    # Skip (with a reason) ends a trial without a ranking; the session goes on.
    skipped = pause_in_a_trial(page, live_study, avoid=repeated["trial_id"])
    page.fill("#reason-input", SKIP_REASON)
    page.click("#btn-skip")
    page.wait_for_function(
        "document.querySelector('#control-feedback').textContent === 'skip applied'"
    )
    page.wait_for_function("window.consoleState.view.path.length > 10")
    page.screenshot(path=str(artifacts_dir / "console_live_session.png"), full_page=True)
    page.locator("#scene-canvas").screenshot(path=str(artifacts_dir / "console_live_canvas.png"))

    watch("Session complete")
    assert headset.result(timeout=scaled(30)).finished == "done"
    # The counter advanced through every phase in order.
    order = [
        "Demographics", "Training | trial 1 of 2", "Training | trial 2 of 2",
        f"Block 1 of 4 · {block_1} | trial 1 of 2", "Block 4 of 4", "Freeform", "Session complete",
    ]  # fmt: skip
    drawn: list[str] = page.evaluate("window.__phases")
    positions = [next(i for i, s in enumerate(drawn) if s.startswith(o)) for o in order]
    assert positions == sorted(positions), drawn
    assert page.is_visible("#summary-card")
    page.screenshot(path=str(artifacts_dir / "console_summary.png"), full_page=True)
    late = browser_context.new_page()  # a console opened after the session sees the same
    late.goto(live_study.page_url)
    late.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session complete'"
    )
    for part in ("#tau-table", "#summary-facts", "#questionnaire-table", "#order-table"):
        assert late.inner_text(part) == page.inner_text(part), part
    late.close()

    live_study.loop_thread.call(live_study.server.stop())  # flush and close the recorder
    folder = live_study.data_dir / "consoletest" / "P001"
    trials = read_table(folder, "trials").to_pylist()
    block, trial_in_block = (int(part[1:]) for part in repeated["trial_id"].split("-"))  # B2-T01
    attempts = [t for t in trials if (t["block"], t["trial_in_block"]) == (block, trial_in_block)]
    assert sorted((t["attempt"], t["status"]) for t in attempts) == [
        (1, "repeated"), (2, "completed"),
    ]  # fmt: skip
    skipped_key = tuple(int(part[1:]) for part in skipped["trial_id"].split("-"))
    assert [
        (t["attempt"], t["status"]) for t in trials
        if (t["block"], t["trial_in_block"]) == skipped_key
    ] == [(skipped["attempt"], "skipped")]  # fmt: skip
    controls = [
        json.loads(e["payload"]) for e in read_table(folder, "events").to_pylist()
        if e["kind"] == "control"
    ]  # fmt: skip
    reasons = [{"action": c["action"], "reason": c["reason"]} for c in controls]
    assert {"action": "repeat", "reason": REASON} in reasons
    assert {"action": "skip", "reason": SKIP_REASON} in reasons
    assert [c["action"] for c in controls][:3] == ["consent", "pause", "resume"]
    repeats = [c.get("trial_id") for c in controls if c["action"] == "repeat"]
    assert repeats == [repeated["trial_id"]], controls

    # Mean tau per condition on the page = numpy's mean of the recorded, scored study trials.
    summary = page.inner_text("#summary-facts")
    assert "7 of 8" in summary  # the skipped trial has no ranking
    for condition in {t["condition"] for t in trials if t["phase"] == "study"}:
        taus = [
            t["tau"] for t in trials
            if t["phase"] == "study" and t["condition"] == condition and t["status"] == "completed"
            and t["tau"] is not None and not math.isnan(t["tau"])
        ]  # fmt: skip
        row = page.locator(f"#tau-table tr[data-condition='{condition}']")
        expected = f"{np.mean(taus):.3f}" if taus else "–"
        assert row.locator("td.mean").inner_text() == expected, condition


def test_on_the_lab_network_the_console_needs_the_token(
    lab_network_study: LiveStudy, page: Any
) -> None:
    from aiohttp import ClientSession, WSMsgType

    from study.recording.schema import read_session

    study = lab_network_study
    page.goto(study.origin + "/")
    page.wait_for_selector("#login:not([hidden])")
    assert page.inner_text("#participant-id") == "participant –"
    assert page.inner_text("#fact-token") == "–"

    async def try_without_token() -> tuple[Any, Any]:
        async with ClientSession() as http:
            ws = await http.ws_connect(study.origin.replace("http", "ws") + "/ws/console")
            await ws.send_json({"kind": "control", "action": "abort", "reason": "not mine"})
            message = await ws.receive(timeout=5)
            return message.type, message.data

    kind, code = study.loop_thread.call(try_without_token())
    assert (kind, code) == (WSMsgType.CLOSE, 4401)
    assert study.session_snapshot()["phase"] == "consent"

    page.fill("#login-token", study.server.console_token)
    page.click("#login-form button")
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P001'"
    )
    page.fill("#reason-input", "participant declined consent")
    page.click("#btn-abort")
    page.click("#btn-abort")
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session aborted'"
    )
    assert page.is_visible("#summary-card")
    assert study.session_snapshot()["finished"] == "aborted"
    study.loop_thread.call(study.server.stop())
    folder = study.data_dir / "consoletest" / "P001"
    assert read_session(folder)["status"] == "aborted"
    controls = [
        json.loads(e["payload"])
        for e in read_table(folder, "events").to_pylist()
        if e["kind"] == "control"
    ]
    assert [(c["action"], c["reason"]) for c in controls] == [
        ("abort", "participant declined consent")
    ]
