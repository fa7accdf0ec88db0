"""The order ledger: each rule, the audit trail it derives state from, durability of appends."""

from __future__ import annotations

import json
import os
import threading
from collections import Counter
from pathlib import Path

import pytest

from study.design.errors import LedgerError
from study.design.ledger import (
    Ledger,
    LedgerEvent,
    LedgerState,
    Status,
    default_ledger_path,
    replay,
    uncovered_orders,
)


@pytest.fixture
def ledger(tmp_path: Path) -> Ledger:
    return Ledger(tmp_path / "ledger" / "study.jsonl", clock=lambda: "2026-12-13T09:00:00+00:00")


PARALLEL = "two sessions at once, in two rooms"
"""The reason to hand out a number while another is in progress (not interrupted: running)."""


def lines(ledger: Ledger) -> list[dict]:
    return [json.loads(line) for line in ledger.path.read_text().splitlines()]


def test_assign_next_hands_out_numbers_in_turn(ledger: Ledger) -> None:
    assert [ledger.assign_next(skip_interrupted=PARALLEL) for _ in range(3)] == [1, 2, 3]
    assert ledger.state().in_progress == (1, 2, 3)


def test_an_aborted_session_frees_its_number(ledger: Ledger) -> None:
    for _ in range(3):
        ledger.assign_next(skip_interrupted=PARALLEL)
    ledger.mark_completed(1)
    ledger.mark_aborted(2, "headset battery died")
    assert ledger.assign_next(skip_interrupted=PARALLEL) == 2
    assert ledger.assign_next(skip_interrupted=PARALLEL) == 4
    state = ledger.state()
    assert state.completed == (1,) and state.in_progress == (2, 3, 4)
    assert state.records[2].assignments == 2 and state.records[2].aborts == 1


def test_only_completed_sessions_use_up_orders(ledger: Ledger) -> None:
    assert [ledger.assign_next(skip_interrupted=PARALLEL) for _ in range(24)] == list(range(1, 25))
    for p in range(1, 25):
        if p % 2:
            ledger.mark_completed(p)
        else:
            ledger.mark_aborted(p, "no-show")
    assert ledger.assign_next() == 2


def test_audit_trail_records_time_action_participant_reason(ledger: Ledger) -> None:
    ledger.assign_next()
    ledger.mark_aborted(1, "participant felt unwell")
    assert lines(ledger) == [
        {
            "time": "2026-12-13T09:00:00+00:00",
            "action": "assign",
            "participant": 1,
            "reason": None,
            "forced": False,
        },
        {
            "time": "2026-12-13T09:00:00+00:00",
            "action": "abort",
            "participant": 1,
            "reason": "participant felt unwell",
            "forced": False,
        },
    ]


def test_a_trail_written_before_the_code_said_number_reads_the_same(ledger: Ledger) -> None:
    """The trail's key is ``participant`` (the number) since the first version; the code's
    ``LedgerEvent.number`` is read from it and written back under it."""
    ledger.path.parent.mkdir(parents=True, exist_ok=True)
    ledger.path.write_text(
        '{"time": "2026-12-13T09:00:00+00:00", "action": "assign", "participant": 3, '
        '"reason": null, "forced": false}\n'
        '{"time": "2026-12-13T09:05:00+00:00", "action": "complete", "participant": 3, '
        '"reason": null, "forced": false}\n',
        encoding="utf-8",
    )
    assert [(e.action, e.number) for e in ledger.events()] == [("assign", 3), ("complete", 3)]
    assert ledger.state().status(3) is Status.COMPLETED
    ledger.mark_aborted(ledger.assign(4), "no-show")
    assert [line["participant"] for line in lines(ledger)] == [3, 3, 4, 4]


def test_state_is_derived_from_the_file_alone(ledger: Ledger) -> None:
    ledger.assign_next()
    ledger.mark_completed(1)
    assert Ledger(ledger.path).state().status(1) is Status.COMPLETED
    assert Ledger(ledger.path).assign_next() == 2


def test_assigning_the_same_participant_twice_is_an_error(ledger: Ledger) -> None:
    ledger.assign(5)
    with pytest.raises(LedgerError, match="participant 5 is already in progress"):
        ledger.assign(5)


def test_assigning_a_completed_participant_is_an_error(ledger: Ledger) -> None:
    ledger.assign(5)
    ledger.mark_completed(5)
    with pytest.raises(LedgerError, match="participant 5 is already completed"):
        ledger.assign(5)


def test_forcing_needs_a_reason_and_is_recorded(ledger: Ledger) -> None:
    ledger.assign(5)
    ledger.mark_completed(5)
    for reason in (None, "  "):
        with pytest.raises(LedgerError, match="needs a reason"):
            ledger.assign(5, force=True, reason=reason)
    ledger.assign(5, force=True, reason="recording lost, re-run")
    assert lines(ledger)[-1]["forced"] is True
    assert lines(ledger)[-1]["reason"] == "recording lost, re-run"
    ledger.mark_aborted(5, "re-run cancelled")
    assert ledger.state().status(5) is Status.COMPLETED, "an abort never undoes a completion"


def test_finishing_needs_a_session_in_progress(ledger: Ledger) -> None:
    with pytest.raises(LedgerError, match="cannot complete participant 1: it is free"):
        ledger.mark_completed(1)
    ledger.assign_next()
    ledger.mark_completed(1)
    with pytest.raises(LedgerError, match="it is completed"):
        ledger.mark_completed(1)
    with pytest.raises(LedgerError, match="cannot abort participant 1"):
        ledger.mark_aborted(1, "late")


def test_an_abort_needs_a_reason(ledger: Ledger) -> None:
    ledger.assign_next()
    with pytest.raises(LedgerError, match="abort needs a reason"):
        ledger.mark_aborted(1, "")


@pytest.mark.parametrize("participant", [0, -1, 2.0, True])
def test_bad_participant_numbers(ledger: Ledger, participant: object) -> None:
    with pytest.raises(LedgerError, match="whole number from 1"):
        ledger.assign(participant)  # type: ignore[arg-type]


def test_a_damaged_line_is_reported_and_nothing_is_appended(ledger: Ledger) -> None:
    ledger.assign_next()
    with ledger.path.open("a") as handle:
        handle.write('{"time": "t", "action": "assi')
    before = ledger.path.read_bytes()
    with pytest.raises(LedgerError, match="line 2 is damaged"):
        ledger.assign_next()
    assert ledger.path.read_bytes() == before


def test_appends_are_fsynced(ledger: Ledger, monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[int] = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    ledger.assign_next()
    ledger.mark_completed(1)
    assert len(synced) == 2


def next_of(ledger: Ledger) -> int:
    return ledger.assign_next(skip_interrupted=PARALLEL)


def test_concurrent_consoles_never_share_a_number(ledger: Ledger) -> None:
    results: list[int] = []
    threads = [
        threading.Thread(target=lambda: results.append(next_of(Ledger(ledger.path))))
        for _ in range(8)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(results) == list(range(1, 9))


def test_replay_is_pure_and_last_event_decides() -> None:
    events = [
        LedgerEvent("t", "assign", 1),
        LedgerEvent("t", "abort", 1, "x"),
        LedgerEvent("t", "assign", 2),
    ]
    state = replay(events)
    assert state.status(1) is Status.FREE and state.status(2) is Status.IN_PROGRESS
    assert state.next_number() == 1


def test_default_location_is_the_data_roots_ledger_folder(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("XVR_DATA_ROOT", raising=False)
    assert default_ledger_path("immersive-xai") == Path("data/ledger/immersive-xai.jsonl")
    monkeypatch.setenv("XVR_DATA_ROOT", "/srv/lab")
    assert default_ledger_path("immersive-xai") == Path("/srv/lab/ledger/immersive-xai.jsonl")


def test_a_refused_action_creates_neither_file_nor_folder(ledger: Ledger) -> None:
    with pytest.raises(LedgerError, match="cannot complete participant 1"):
        ledger.mark_completed(1)
    with pytest.raises(LedgerError, match="needs a reason"):
        ledger.assign(2, force=True)
    assert not ledger.path.parent.exists()


def test_the_next_number_waits_for_an_interrupted_one_unless_skipped_with_a_reason(
    tmp_path: Path,
) -> None:
    ledger = Ledger(tmp_path / "day1.jsonl", order_count=24)
    assert ledger.assign_next() == 1  # P001's session then crashes: in progress
    with pytest.raises(LedgerError) as refused:
        ledger.assign_next(study="day1")
    message = str(refused.value)
    assert message.startswith("P001 is still in progress in the order ledger of day1")
    assert "xvr serve --study day1 --participant 1 --resume" in message  # how to resume it
    assert "xvr design abort 1 --study day1 --reason TEXT" in message  # how to abort it
    assert "--skip-interrupted REASON" in message
    with pytest.raises(LedgerError, match="needs a reason"):
        ledger.assign_next(skip_interrupted=" ")
    assert [e.action for e in ledger.events()] == ["assign"]  # refusals write nothing
    assert ledger.assign_next(skip_interrupted="P001 comes back after lunch") == 2
    assert ledger.events()[-1].reason == "skipped the interrupted P001: P001 comes back after lunch"


def completed_orders(state: LedgerState) -> Counter[int]:
    return Counter((p - 1) % 24 for p in state.completed)


def test_a_crashed_number_left_in_progress_has_its_order_run_by_a_later_number(
    tmp_path: Path,
) -> None:
    # The lab day of the order-ledger check: 24 completed sessions wanted; P005 crashes and
    # is never resumed or aborted, so every later number is handed out past it.
    ledger = Ledger(tmp_path / "day.jsonl", order_count=24)
    handed_out = []
    while len(ledger.state().completed) < 24:
        skip = "P005 crashed; resumed later if they return" if ledger.state().in_progress else None
        number = ledger.assign_next(skip_interrupted=skip)
        handed_out.append(number)
        if number != 5:
            ledger.mark_completed(number)
    state = ledger.state()
    # Before: 25 came after 24, and its order 0 ran twice while order 4 never ran.
    assert handed_out == [*range(1, 25), 29]
    assert completed_orders(state) == Counter(range(24))  # each of the 24 orders once
    assert uncovered_orders(state, 24) == [] and state.in_progress == (5,)
    assert state.next_number() == 25  # the second round starts where it would


def test_a_crashed_number_given_up_is_the_next_one_handed_out(tmp_path: Path) -> None:
    ledger = Ledger(tmp_path / "day.jsonl", order_count=24)
    for _ in range(4):
        ledger.mark_completed(ledger.assign_next())
    assert ledger.assign_next() == 5  # and crashes
    ledger.mark_aborted(5, "participant left after the crash")
    assert ledger.assign_next() == 5  # its order, before number 6's


def test_the_next_number_runs_the_order_with_the_fewest_completed_sessions() -> None:
    def done(*numbers: int) -> list[LedgerEvent]:
        return [LedgerEvent("t", a, p) for p in numbers for a in ("assign", "complete")]

    assert replay(done(1, 2, 3), order_count=24).next_number() == 4
    assert replay(done(*range(1, 25)), order_count=24).next_number() == 25
    # 1-23 and 25 completed, 24 free (aborted): 24 runs the one order not yet run.
    aborted = [LedgerEvent("t", "assign", 24), LedgerEvent("t", "abort", 24, "x")]
    assert replay([*done(*range(1, 24), 25), *aborted], order_count=24).next_number() == 24
    # Without orders (order_count 1) it is the smallest free number, as before.
    assert replay(done(2, 3)).next_number() == 1
