"""The console's fold of hub events (sans I/O), with the real hub's event and snapshot shapes."""

from __future__ import annotations

from typing import Any

import pytest

from study.console.view import MAX_LOG_ENTRIES, ConsoleView, trial_positions


def event(kind: str, **fields: Any) -> dict[str, Any]:
    return {"kind": kind, "participant": "P001", "t": 1.0, **fields}


def step(trial_id: str, attempt: int, x: float) -> dict[str, Any]:
    return event("step", trial_id=trial_id, attempt=attempt, pose={"x": x, "y": 0.0, "yaw": 0.0},
                 g_star=[0.5] * 15, distances=[6.0] * 360)  # fmt: skip


SERVER_SNAPSHOT = {
    "study": "demo",
    "server": {"host": "127.0.0.1", "port": 8765, "pairing_token": "tok"},
    "sessions": [
        {"participant": "P001", "phase": "paused", "paused_from": "driving", "trial_id": "B1-T02",
         "attempt": 1, "block": 1, "condition": "XAI", "connected": True, "device_id": "quest-a",
         "block_order": ["XAI", "None", "Lidar", "XAI+Lidar"], "step_ms": 1.5,
         "data_path": "data/raw/demo/P001"},
        {"participant": "P002", "phase": "demographics", "connected": False, "block_order": []},
    ],
}  # fmt: skip


def test_the_path_belongs_to_the_current_attempt() -> None:
    view = ConsoleView()
    view.apply(event("trial", trial_id="B1-T01", attempt=1), 0.0)
    for x in (0.0, 0.1, 0.2):
        view.apply(step("B1-T01", 1, x), 0.0)
    view.apply(event("trial", trial_id="B1-T01", attempt=2), 0.0)  # repeated
    view.apply(step("B1-T01", 1, 0.3), 0.0)  # a late step of the replaced attempt
    view.apply(step("B1-T01", 2, 0.0), 0.0)
    snapshot = view.snapshot("P001", {})
    assert [p["x"] for p in snapshot["path"]] == [0.0]
    assert snapshot["trial"]["attempt"] == 2
    assert len(snapshot["step"]["sector_rays"]) == 15


def test_a_repeated_trial_command_keeps_the_path() -> None:
    view = ConsoleView()
    view.apply(event("trial", trial_id="T1", attempt=1), 0.0)
    view.apply(step("T1", 1, 0.4), 0.0)
    view.apply(event("trial", trial_id="T1", attempt=1), 0.0)  # resent after a reconnect
    assert len(view.snapshot("P001", {})["path"]) == 1


def test_pause_keeps_what_was_paused() -> None:
    view = ConsoleView()
    view.apply(event("phase", phase="driving", trial_id="B1-T02", block=1), 0.0)
    view.apply(event("phase", phase="paused", trial_id="B1-T02", block=1), 0.0)
    assert view.snapshot("P001", {})["phase"] == {
        "kind": "phase", "participant": "P001", "t": 1.0, "phase": "driving",
        "trial_id": "B1-T02", "block": 1, "paused": True, "received_at": 0.0,
    }  # fmt: skip
    view.apply(event("phase", phase="driving", trial_id="B1-T02", block=1), 0.0)
    assert "paused" not in view.snapshot("P001", {})["phase"]


def test_histories_are_per_participant_and_the_log_is_bounded() -> None:
    view = ConsoleView()
    for i in range(MAX_LOG_ENTRIES + 5):
        view.apply(event("log", message=f"line {i}"), 0.0)
    view.apply({**event("ranking", trial_id="B1-T01", tau=0.4), "participant": "P002"}, 0.0)
    first = view.snapshot("P001", {})
    assert len(first["log"]) == MAX_LOG_ENTRIES
    assert first["log"][-1]["message"] == f"line {MAX_LOG_ENTRIES + 4}"
    assert first["rankings"] == []
    assert view.snapshot("P002", {})["rankings"][0]["tau"] == 0.4


def test_heartbeats_are_stamped_with_the_wall_clock() -> None:
    view = ConsoleView()
    prepared = view.apply(event("heartbeat"), 1_800_000_000.5)
    assert prepared["received_at"] == 1_800_000_000.5
    headset = view.snapshot("P001", {})["headset"]
    assert headset == {"connected": True, "last_heartbeat": 1_800_000_000.5}
    assert view.apply(event("log"), 7.0)["received_at"] == 7.0


def test_the_servers_session_fills_what_the_history_lacks() -> None:
    view = ConsoleView()
    assert view.choose(None, SERVER_SNAPSHOT) == "P001"
    assert view.choose("P002", SERVER_SNAPSHOT) == "P002"
    snapshot = view.snapshot("P001", SERVER_SNAPSHOT)
    assert snapshot["participants"] == ["P001", "P002"]
    assert snapshot["session"]["study"] == "demo"
    assert snapshot["session"]["order"][3] == {"block": 4, "condition": "XAI+Lidar"}
    assert snapshot["headset"] == {"connected": True, "device_id": "quest-a", "step_ms": 1.5}
    assert snapshot["phase"]["phase"] == "driving" and snapshot["phase"]["paused"] is True
    assert snapshot["server"]["port"] == 8765
    assert snapshot["session"]["pairing_token"] == "tok"
    assert snapshot["session"]["data_path"] == "data/raw/demo/P001"


def test_block_times_span_each_blocks_phase_events() -> None:
    view = ConsoleView()
    for t, phase, block in [(5.0, "driving", 0), (10.0, "trial_ready", 1), (20.0, "ranking", 1),
                            (35.0, "questionnaire", 1), (40.0, "trial_ready", 2)]:  # fmt: skip
        view.apply({**event("phase", phase=phase, block=block, condition="XAI"), "t": t}, 0.0)
    snapshot = view.snapshot("P001", {})
    assert snapshot["block_times"] == [
        {"block": 1, "start": 10.0, "end": 35.0, "condition": "XAI"},
        {"block": 2, "start": 40.0, "end": 40.0, "condition": "XAI"},
    ]
    assert (snapshot["started_t"], snapshot["last_t"]) == (5.0, 40.0)


def test_a_ranking_gets_its_trials_condition_for_late_consoles() -> None:
    view = ConsoleView()
    view.apply(event("trial", trial_id="B2-T03", attempt=1, block=2, trial_in_block=3,
                     phase="study", condition="Lidar"), 0.0)  # fmt: skip
    sent = view.apply(event("ranking", trial_id="B2-T03", attempt=1, tau=0.2), 0.0)
    assert (sent["condition"], sent["block"], sent["trial_in_block"]) == ("Lidar", 2, 3)
    other = view.apply(event("ranking", trial_id="B2-T04", attempt=1, tau=0.1), 0.0)
    assert "condition" not in other
    assert view.snapshot("P001", {})["rankings"][0]["condition"] == "Lidar"


def test_a_number_started_again_after_an_abort_gets_a_fresh_history() -> None:
    view = ConsoleView()
    view.apply(event("ranking", trial_id="B1-T01", tau=0.4), 0.0)
    view.apply(event("phase", phase="aborted", reason="declined"), 0.0)
    view.apply({"kind": "lobby", "participant": None, "started": "P001"}, 0.0)
    view.apply(event("phase", phase="consent"), 0.0)
    again = view.snapshot("P001", {})
    assert again["rankings"] == [] and again["phase"]["phase"] == "consent"


def test_a_console_without_a_participant_follows_the_live_session() -> None:
    view = ConsoleView()
    day: dict[str, list[dict[str, Any]]] = {
        "sessions": [
            {"participant": "P001", "finished": "completed"},
            {"participant": "P002", "finished": None},
        ]
    }
    assert view.choose(None, day) == "P002"  # not the day's first session
    assert view.choose("P001", day) == "P001"  # an address that names one keeps it
    day["sessions"][1]["finished"] = "aborted"
    assert view.choose(None, day) == "P002"  # between sessions: the one started last
    assert view.choose(None, {"sessions": []}) is None


OUTLINE = {
    "training": ["T-a", "T-b"],
    "order": [
        {"block": 1, "condition": "XAI", "scenarios": ["S1", "S2", "S3"]},
        {"block": 2, "condition": "None", "scenarios": ["S4", "S5", "S6"]},
    ],
}


def timed(kind: str, t: float, **fields: Any) -> tuple[dict[str, Any], float]:
    """An event at session time ``t``, received at Unix time 1000 + t."""
    return {**event(kind, **fields), "t": t}, 1000.0 + t


def test_trial_positions_count_training_first_then_the_blocks_in_order() -> None:
    assert trial_positions(OUTLINE) == {
        "T1": 1, "T2": 2, "B1-T01": 3, "B1-T02": 4, "B1-T03": 5,
        "B2-T01": 6, "B2-T02": 7, "B2-T03": 8,
    }  # fmt: skip


def test_progress_counts_trials_and_projects_the_end_from_the_mean_so_far() -> None:
    view = ConsoleView()
    for ev, at in (
        timed("session", 0.0, **OUTLINE),
        timed("phase", 10.0, phase="demographics"),
        timed("phase", 20.0, phase="trial_ready", trial_id="T1", block=0),
        timed("ranking", 50.0, trial_id="T1", tau=0.2),
        timed("phase", 55.0, phase="trial_ready", trial_id="T2", block=0),
        timed("ranking", 80.0, trial_id="T2", tau=0.4),
    ):
        view.apply(ev, at)
    ev, at = timed("phase", 85.0, phase="driving", trial_id="B1-T01", block=1)
    progress = view.apply(ev, at)["progress"]
    # Trial 3 of 8; 2 done in 60 s (first shown at 20, last ended at 80): 30 s each, 6 to go.
    assert (progress["trial"], progress["trials_total"], progress["trials_done"]) == (3, 8, 2)
    assert progress["mean_trial_s"] == pytest.approx(30.0)
    assert progress["expected_end_at"] == pytest.approx(1000.0 + 80.0 + 6 * 30.0)
    assert progress["elapsed_s"] == pytest.approx(85.0 - 10.0)  # since demographics
    assert progress["at"] == at
    ev, at = timed("control", 95.0, ok=True, action="skip", trial_id="B1-T01", reason="x")
    progress = view.apply(ev, at)["progress"]
    assert progress["trials_done"] == 3  # a skipped trial is done too
    assert progress["mean_trial_s"] == pytest.approx((95.0 - 20.0) / 3)
    assert progress["expected_end_at"] == pytest.approx(1000.0 + 95.0 + 5 * (75.0 / 3))
    assert view.snapshot("P001", {})["progress"] == progress


def test_progress_before_the_first_trial_has_no_expected_end() -> None:
    view = ConsoleView()
    view.apply(*timed("session", 0.0, **OUTLINE))
    progress = view.snapshot("P001", {})["progress"]
    assert (progress["trial"], progress["trials_done"], progress["trials_total"]) == (None, 0, 8)
    assert progress["expected_end_at"] is None and progress["elapsed_s"] is None


def test_the_log_keeps_controls_errors_links_rankings_and_milestones() -> None:
    view = ConsoleView()
    sequence = [
        (event("phase", phase="consent"), True),
        (event("control", ok=True, action="consent"), True),
        (event("connection", connected=True), True),
        (event("phase", phase="demographics"), True),
        (event("phase", phase="trial_ready", trial_id="T1", block=0), True),  # training begins
        (event("phase", phase="driving", trial_id="T1", block=0), False),
        (event("rejected", code="malformed_json", reason="x", seq=None), True),
        (event("connection", connected=False), True),
        (event("ranking", trial_id="T1", tau=0.1), True),
        (event("phase", phase="trial_ready", trial_id="T2", block=0), False),  # same block
        (event("control", ok=False, action="resume", code="wrong_state"), True),
        (event("phase", phase="trial_ready", trial_id="B1-T01", block=1), True),  # block 1
        (event("phase", phase="paused", trial_id="B1-T01", block=1), False),
        (event("phase", phase="trial_ready", trial_id="B1-T01", block=1), False),  # resumed
        (event("step", trial_id="B1-T01", attempt=1), False),
        (event("phase", phase="questionnaire", block=1), True),
        (event("log", level="error", message="internal error"), True),
    ]
    logged = [bool(view.apply(ev, 0.0).get("logged")) for ev, _ in sequence]
    assert logged == [expected for _, expected in sequence]
    assert len(view.snapshot("P001", {})["log"]) == sum(logged)
