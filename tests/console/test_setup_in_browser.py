"""Before the session, in headless Chromium: choose the participant, start, and start the next.

The server is ``xvr serve``'s without ``--participant``
(``study.server.launch.start_lobby_server``): it listens with no session, a
virtual headset that connects early is told ``not_started`` and keeps trying,
and the console's Before-the-session card proposes, previews and starts.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from study.design.ledger import Ledger, Status
from study.server.launch import plan_for
from tests.console.conftest import LiveStudy, scaled
from tests.console.test_live_session import wait_for

pytestmark = [pytest.mark.network, pytest.mark.slow]


def conditions_shown(page: Any) -> list[str]:
    rows = page.locator("#setup-order tbody tr")
    return [rows.nth(i).locator("td").nth(1).inner_text() for i in range(rows.count())]


def planned_conditions(inputs: Any, number: int) -> list[str]:
    return ["training"] + [b["condition"] for b in plan_for(inputs, number).outline()["order"]]


def test_the_participant_is_chosen_and_started_in_the_console(
    lobby_study: LiveStudy, page: Any, artifacts_dir: Path
) -> None:
    ledger_file = lobby_study.data_dir.parent / "ledger" / "lobbytest.jsonl"
    headset = lobby_study.start_headset(speed=80.0)  # before any session: it keeps trying
    page.goto(lobby_study.page_url)
    page.wait_for_selector("#setup-card:not([hidden])")
    assert page.inner_text("#phase-title") == "Before the session"
    assert page.input_value("#setup-study") == "lobbytest"
    proposal = page.inner_text("#setup-proposal")
    assert "P001" in proposal and "next in the order ledger" in proposal
    assert conditions_shown(page) == planned_conditions(lobby_study.inputs, 1)
    assert page.inner_text("#btn-start") == "Start P001"
    assert lobby_study.server.token in page.inner_text("#setup-headset")
    wait_for(
        lambda: "is on the network, waiting" in page.inner_text("#setup-headset"),
        what="the early headset on the card",
    )

    # Another participant, typed in: the card shows that participant's own block order.
    page.fill("#setup-participant", "3")
    page.wait_for_function("document.querySelector('#setup-proposal').textContent.includes('P003')")
    assert "entered by the experimenter" in page.inner_text("#setup-proposal")
    assert conditions_shown(page) == planned_conditions(lobby_study.inputs, 3)
    # A study name that cannot be a folder: the reason is shown and nothing can start.
    page.fill("#setup-study", "../elsewhere")
    page.wait_for_function(
        "document.querySelector('#setup-proposal').textContent.includes('folder name')"
    )
    assert page.is_disabled("#btn-start")
    page.fill("#setup-study", "lobbytest")
    page.click("#btn-next")
    page.wait_for_function("document.querySelector('#btn-start').textContent === 'Start P001'")
    page.screenshot(path=str(artifacts_dir / "console_before_session.png"), full_page=True)
    assert lobby_study.server.runtimes == []  # nothing started by choosing

    page.click("#btn-start")
    page.wait_for_selector("#setup-card", state="hidden")
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P001'"
    )
    assert "participant=" not in page.url  # the bare address follows the live session
    page.wait_for_function(
        "document.querySelector('#fact-participant').textContent"
        " === 'P001 (next in the order ledger)'"
    )
    assert Ledger(ledger_file).state().status(1) is Status.IN_PROGRESS
    # The headset that was refused while no session ran is now in, waiting for consent.
    wait_for(lambda: "headset connected" in page.inner_text("#headset-status"), what="headset")
    assert lobby_study.session_snapshot()["phase"] == "consent"
    page.click("#btn-consent")
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent !== 'Before the session'"
    )

    # The participant stops: abort (asked twice); the card comes back and proposes the freed number.
    page.fill("#reason-input", "participant felt unwell")
    page.click("#btn-abort")
    page.click("#btn-abort")
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session aborted'"
    )
    assert headset.result(timeout=scaled(20)).errors == []
    page.wait_for_selector("#setup-card:not([hidden])")
    page.wait_for_function(
        "document.querySelector('#setup-proposal').textContent.includes('recorded: aborted')"
    )
    assert "P001" in page.inner_text("#setup-proposal")
    events = [json.loads(line) for line in ledger_file.read_text().splitlines()]
    assert [(e["action"], e["participant"]) for e in events] == [("assign", 1), ("abort", 1)]
    page.screenshot(path=str(artifacts_dir / "console_next_participant.png"), full_page=True)


def test_the_bare_address_follows_the_live_session_of_the_day(
    lobby_study: LiveStudy, page: Any, browser_context: Any
) -> None:
    server, call = lobby_study.server, lobby_study.loop_thread.call
    page.goto(lobby_study.page_url)
    page.wait_for_selector("#setup-card:not([hidden])")
    page.click("#btn-start")  # P001, the day's first session
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P001'"
    )
    # The address stays bare, so a bookmark of it (or a reload) is not pinned to P001.
    assert "participant=" not in page.url
    answer = call(server.hub.control("abort", reason="participant left", participant="P001"))
    assert answer["ok"], answer
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session aborted'"
    )
    assert call(server.hub.setup("start", study="lobbytest", participant="P002"))["ok"]
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P002'"
    )
    assert "participant=" not in page.url

    fresh = browser_context.new_page()  # a new tab on the bare address
    fresh.goto(lobby_study.page_url)
    fresh.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P002'"
    )
    fresh.wait_for_selector("#btn-consent:not([hidden])")  # the live session waits for it
    fresh.close()
    page.reload()
    page.wait_for_function(
        "document.querySelector('#participant-id').textContent === 'participant P002'"
    )
    page.wait_for_selector("#btn-consent:not([hidden])")
    # An address that names a participant still shows that one.
    page.goto(lobby_study.page_url + "&participant=P001")
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session aborted'"
    )
    assert page.inner_text("#participant-id") == "participant P001"


def test_after_a_crash_the_card_lists_the_interrupted_session_first_with_resume_and_abort(
    lobby_study: LiveStudy, page: Any, artifacts_dir: Path
) -> None:
    from study.console import add_console_routes
    from study.server.launch import start_lobby_server

    call = lobby_study.loop_thread.call
    ledger_dir = lobby_study.data_dir.parent / "ledger"
    first = lobby_study.server
    assert call(first.hub.setup("start", study="lobbytest"))["ok"]
    call(first.hub.control("consent", note="signed", participant="P001"))
    lobby_study.start_headset(speed=80.0)

    async def completed_trials() -> int:
        return int(first.runtimes[0].snapshot()["completed_trials"])

    wait_for(lambda: call(completed_trials()) >= 1, what="a first recorded trial")
    call(first.stop())  # the crash: P001 stays in progress in the ledger and its recording
    restarted = call(
        start_lobby_server(
            lobby_study.inputs,
            data_dir=lobby_study.data_dir,
            ledger_dir=ledger_dir,
            port=0,
            console=add_console_routes,
        )
    )
    try:
        done = call(completed_trials())
        outline = plan_for(lobby_study.inputs, 1).outline()
        total = len(outline["training"]) + sum(len(b["scenarios"]) for b in outline["order"])
        page.goto(restarted.console_url("127.0.0.1"))
        page.wait_for_selector("#setup-interrupted:not([hidden])")
        rows = page.locator("#setup-interrupted-list li")
        assert rows.count() == 1
        assert rows.nth(0).inner_text().startswith("P001")
        assert f"{done} of {total} trials recorded" in rows.nth(0).inner_text()
        assert page.inner_text("#btn-start") == "Resume P001"  # not the next new participant
        assert "interrupted" in page.inner_text("#setup-proposal")
        assert rows.nth(0).locator("button[data-action=resume]").inner_text() == "Resume P001"
        page.screenshot(path=str(artifacts_dir / "console_interrupted.png"), full_page=True)

        # Abort needs a reason; without one nothing changes.
        rows.nth(0).locator("button[data-action=abort]").click()
        page.wait_for_function(
            "document.querySelector('#setup-feedback').textContent.includes('reason field')"
        )
        assert Ledger(ledger_dir / "lobbytest.jsonl").state().status(1) is Status.IN_PROGRESS
        page.fill("#setup-abort-reason", "participant had to leave")
        rows.nth(0).locator("button[data-action=abort]").click()
        page.wait_for_selector("#setup-interrupted", state="hidden")
        page.wait_for_function(
            "document.querySelector('#setup-proposal').textContent.includes('recorded: aborted')"
        )
        assert page.inner_text("#btn-start") == "Start P001"  # the freed number, anew
        assert Ledger(ledger_dir / "lobbytest.jsonl").state().status(1) is Status.FREE
        recorded = lobby_study.data_dir / "lobbytest" / "P001" / "session.json"
        assert json.loads(recorded.read_text())["status"] == "aborted"
    finally:
        call(restarted.stop())
