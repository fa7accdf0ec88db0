"""The console page in headless Chromium, driven by a scripted session through a FakeHub.

These tests read what an experimenter reads (the page's text) and press what
they press; the hub records what reached the session.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.console.conftest import RECORD_PHASES, ConsoleServer, scaled
from tests.console.fake_hub import ScriptedSession, session_outline

pytestmark = [pytest.mark.network, pytest.mark.slow]


def start_session(console: ConsoleServer, **options: Any) -> ScriptedSession:
    async def create() -> ScriptedSession:
        session = ScriptedSession(console.hub, **options)
        asyncio.get_running_loop().create_task(session.run())
        return session

    return console.server.call(create())


def wait_until(predicate: Any, timeout: float = 10.0) -> None:
    limit = scaled(timeout)  # the time needed on an idle machine, longer on a busy one
    deadline = time.monotonic() + limit
    while not predicate():
        assert time.monotonic() < deadline, f"condition not reached within {limit:.0f} s"
        time.sleep(0.02)


def test_phase_and_trial_counter_advance_to_the_summary(
    console_server: ConsoleServer, page: Any
) -> None:
    page.goto(console_server.page_url())
    page.wait_for_selector("#console-link.status-ok")
    page.evaluate(RECORD_PHASES)  # every title the page shows, however busy the machine is
    session = start_session(console_server, blocks=2, trials=3, step_s=0.03)
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session complete'",
        timeout=30_000,
    )
    seen: list[str] = page.evaluate("window.__phases")
    study_views = [s for s in seen if s.startswith("Block")]

    def first(view: str) -> int:  # the detail goes on with the trial's step ("· robot driving")
        return next(i for i, shown in enumerate(study_views) if shown.startswith(view))

    assert first("Block 1 of 2 · XAI | trial 1 of 3") < first("Block 1 of 2 · XAI | trial 3 of 3")
    assert first("Block 1 of 2 · XAI | trial 3 of 3") < first("Block 2 of 2 · None | trial 2 of 3")
    assert page.locator("#phase-steps li.current").inner_text() == "Done"
    assert page.is_visible("#summary-card")
    summary = page.inner_text("#summary-facts")
    assert "6 of 6" in summary and "data/raw/demo/P007" in summary
    # Running mean tau per condition equals numpy's mean of the session's taus.
    for condition in ("XAI", "None"):
        taus = [tau for name, tau in session.taus if name == condition]
        row = page.locator(f"#tau-table tr[data-condition='{condition}']")
        assert row.locator("td.mean").inner_text() == f"{np.mean(taus):.3f}"
        assert row.locator("td").nth(1).inner_text() == str(len(taus))
    # Questionnaire answers arrived in the table (Q3 of block 2: 1 + (3 + 1) % 7).
    assert page.inner_text("#questionnaire-table td[data-item='Q3'][data-block='2']") == "5"


def test_pause_holds_the_next_trial_until_resume(console_server: ConsoleServer, page: Any) -> None:
    page.goto(console_server.page_url())
    session = start_session(console_server, blocks=1, trials=5, steps=100, step_s=0.03)
    # any of the first three trials (under load the page may first draw a later one);
    # later trials must remain to show that resume lets them start
    page.wait_for_function(
        "/^trial [1-3] of 5/.test(document.querySelector('#phase-detail').textContent)"
    )
    page.click("#btn-pause")
    page.wait_for_selector("#paused-banner:not([hidden])")
    wait_until(lambda: session.held)  # the session is blocked at the pause, not just flagged
    held_at = len(session.presented)
    assert page.is_visible("#btn-resume") and not page.is_visible("#btn-pause")
    page.click("#btn-resume")
    wait_until(lambda: len(session.presented) > held_at)
    page.wait_for_selector("#paused-banner", state="hidden")
    assert [a for a, _, _ in console_server.hub.controls] == ["pause", "resume"]
    log = page.inner_text("#event-log")
    assert "pause" in log and "resume" in log


def test_repeat_needs_a_reason_records_it_and_represents_the_trial(
    console_server: ConsoleServer, page: Any, artifacts_dir: Path
) -> None:
    page.goto(console_server.page_url())
    session = start_session(
        console_server, blocks=1, trials=2, training_trials=0, steps=120, step_s=0.03
    )
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent.startsWith('Block 1')"
    )
    page.wait_for_function("window.consoleState.view.path.length > 6")
    page.click("#btn-pause")  # holds the trial, however slow the machine is
    page.wait_for_selector("#paused-banner:not([hidden])")
    page.screenshot(path=str(artifacts_dir / "console_live_view.png"), full_page=True)
    page.locator("#scene-canvas").screenshot(path=str(artifacts_dir / "console_canvas.png"))

    page.click("#btn-repeat")
    assert "reason is required" in page.inner_text("#control-feedback")
    assert console_server.hub.controls == [("pause", None, None)]
    reason = "participant pressed A before looking"
    page.fill("#reason-input", reason)
    page.click("#btn-repeat")
    page.wait_for_function(
        "document.querySelector('#control-feedback').textContent === 'repeat applied'"
    )
    assert console_server.hub.controls == [("pause", None, None), ("repeat", reason, None)]
    page.click("#btn-resume")
    page.wait_for_function(
        "document.querySelector('#scenario-label').textContent.includes('attempt 2')"
    )
    (repeated,) = session.repeated
    assert repeated[1] == 1
    position = session.presented.index(repeated)
    assert session.presented[position + 1] == (repeated[0], 2)
    assert reason in page.inner_text("#event-log")
    assert page.input_value("#reason-input") == ""


def test_abort_asks_twice_and_ends_the_session(console_server: ConsoleServer, page: Any) -> None:
    page.goto(console_server.page_url())
    start_session(console_server, blocks=1, trials=3, steps=30, step_s=0.05)
    page.wait_for_function("document.querySelector('#phase-title').textContent === 'Training'")
    page.fill("#reason-input", "participant felt unwell")
    page.click("#btn-abort")
    assert page.inner_text("#btn-abort") == "Click again to abort"
    assert console_server.hub.controls == []
    page.click("#btn-abort")
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session aborted'"
    )
    assert console_server.hub.controls == [("abort", "participant felt unwell", None)]
    assert page.is_visible("#summary-card") and page.is_disabled("#btn-pause")


def test_notes_are_timestamped_in_the_log(console_server: ConsoleServer, page: Any) -> None:
    page.goto(console_server.page_url())
    page.wait_for_selector("#console-link.status-ok")
    page.fill("#note-input", "participant adjusted the strap")
    page.press("#note-input", "Enter")
    page.wait_for_selector("#control-feedback.ok")
    entry = page.locator("#event-log li").first
    assert "participant adjusted the strap" in entry.inner_text()
    assert entry.locator(".t").inner_text().count(":") == 2
    assert console_server.hub.controls == [("note", None, "participant adjusted the strap")]


def test_a_late_console_sees_the_session_so_far(console_server: ConsoleServer, page: Any) -> None:
    session = start_session(console_server, blocks=1, trials=2, step_s=0.01)
    wait_until(lambda: session.phase == "done")
    page.goto(console_server.page_url())
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session complete'"
    )
    assert page.inner_text("#participant-id") == "participant P007"
    assert page.locator("#order-table tbody tr").count() == 2  # training row + one block
    assert page.inner_text("#ranking-tau") != "–"


def test_a_console_shows_nothing_until_the_token_is_given_then_keeps_it(
    console_server: ConsoleServer, page: Any
) -> None:
    console = console_server
    console.hub.publish(session_outline([], []))
    page.goto(console.page_url(with_token=False))
    page.wait_for_selector("#login:not([hidden])")
    assert page.inner_text("#participant-id") == "participant –"
    page.fill("#login-token", "wrong")
    page.click("#login-form button")
    page.wait_for_selector("#login:not([hidden])")
    assert page.inner_text("#participant-id") == "participant –"
    page.fill("#login-token", console.token)
    page.click("#login-form button")
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P007'"
    )
    assert page.is_hidden("#login")
    assert console.token not in page.url  # the browser keeps it as a cookie, not in the address
    page.reload()
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P007'"
    )
    assert page.is_hidden("#login")


def test_the_printed_address_sets_a_cookie_and_drops_the_token(
    console_server: ConsoleServer, page: Any
) -> None:
    console_server.hub.publish(session_outline([], []))
    page.goto(console_server.page_url(participant="P007"))
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P007'"
    )
    assert page.url == f"{console_server.url}/?participant=P007"
    page.goto(console_server.page_url(with_token=False))  # the bare address: the cookie is enough
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P007'"
    )
    assert page.is_hidden("#login")


def test_consent_is_confirmed_once_and_late_consoles_know_it(
    console_server: ConsoleServer, page: Any, browser_context: Any
) -> None:
    console_server.hub.publish(session_outline([], []))
    page.goto(console_server.page_url())
    page.wait_for_selector("#btn-consent:not([hidden])")
    assert page.inner_text("#consent-state") == "consent not confirmed"
    page.click("#btn-consent")
    page.wait_for_selector("#btn-consent", state="hidden")
    assert page.inner_text("#consent-state") == "consent confirmed"
    assert console_server.hub.controls == [("consent", None, None)]
    late = browser_context.new_page()
    try:
        late.goto(console_server.page_url())
        late.wait_for_function(
            "document.querySelector('#consent-state').textContent === 'consent confirmed'"
        )
        assert late.is_hidden("#btn-consent")
    finally:
        late.close()


def test_a_console_can_switch_between_the_servers_sessions(
    console_server: ConsoleServer, page: Any
) -> None:
    hub = console_server.hub
    for participant in ("P001", "P002"):
        hub.publish({**session_outline([], []), "participant": participant})
    page.goto(console_server.page_url(participant="P002"))
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P002'"
    )
    assert page.is_visible("#participant-select")
    page.select_option("#participant-select", "P001")
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P001'"
    )
    assert "participant=P001" in page.url
