"""A resumed session's earlier server runs rebuilt from its recording (sans I/O, and one real
folder): the events the hub published then, in its shapes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from study.console.recorded import events_from_records, recorded_events
from tests.console.wire_schemas import check_event


def record(number: int, source: str, kind: str, **payload: Any) -> dict[str, Any]:
    return {"seq": number, "t": float(number), "wall_time": "2026-12-22T10:00:00.000Z",
            "source": source, "kind": kind, "payload": payload}  # fmt: skip


ATTEMPT = {"phase": "study", "block": 1, "trial_in_block": 2, "trial_index": 4}
RECORDS = [
    record(0, "recorder", "session_started", participant="P001"),
    record(1, "server", "phase", phase="consent", item=-1),
    record(
        2, "console", "control", action="consent", reason=None, note=None, phase="consent", item=-1
    ),
    record(
        3,
        "server",
        "connection",
        connected=True,
        resumed=False,
        connection_id="c1",
        device_id="quest-a",
    ),
    record(4, "recorder", "demographics_recorded"),
    record(
        5,
        "server",
        "phase",
        phase="trial_ready",
        item=3,
        trial_id="B1-T01",
        attempt=1,
        block=1,
        condition="XAI",
        scenario_id="S01",
    ),
    record(
        6,
        "server",
        "ranking",
        trial_id="B1-T01",
        attempt=1,
        ranking=["o2", "o1"],
        revisions=0,
        headset_response_time_s=2.0,
        tau=-1.0,
    ),
    record(
        7,
        "console",
        "control_refused",
        action="resume",
        code="wrong_state",
        reason="not paused",
        state="trial_ready",
    ),
    record(
        8,
        "server",
        "rejected",
        code="malformed_json",
        reason="x",
        state="driving",
        seq=None,
        message_type=None,
    ),
    record(9, "recorder", "questionnaire_recorded", block=1),
    record(
        9,
        "headset",
        "presence",
        in_vr=False,
        visible=True,
        present=False,
        reported=True,
        phase="driving",
        item=5,
        trial_id="B1-T02",
        attempt=1,
    ),
    record(
        9,
        "server",
        "away_repeat",
        trial_id="B1-T02",
        attempt=1,
        next_attempt=2,
        during="drive",
        seen_drive_fraction=0.25,
        seen_hold_fraction=0.0,
    ),
    record(10, "recorder", "trial_begin", **ATTEMPT, attempt=1),
    record(
        11,
        "recorder",
        "session_resumed",
        recorded_trials=2,
        interrupted={"phase": "study", "trial_index": 4, "attempt": 1},
    ),
    record(12, "server", "phase", phase="trial_ready", item=5, trial_id="B1-T02", attempt=2),
]
TRIALS = [
    {**ATTEMPT, "trial_in_block": 1, "trial_index": 3, "attempt": 1, "object_ids": ["o1", "o2"],
     "importance": [0.25, 0.75], "status": "completed"},
    {**ATTEMPT, "attempt": 1, "object_ids": ["o1", "o2"], "importance": None, "status": "aborted"},
]  # fmt: skip
ANSWERS = [{"block": 1, "item": "Q1", "answer": 6}, {"block": 1, "item": "Q2", "answer": 2}]


def test_the_earlier_runs_come_back_as_the_hubs_events_up_to_the_last_resume() -> None:
    events = events_from_records(RECORDS, TRIALS, ANSWERS, "P001")
    for event in events:
        check_event(event)
    assert [(e["kind"], e.get("phase") or e.get("action") or e.get("code")) for e in events] == [
        ("phase", "consent"), ("control", "consent"), ("connection", None),
        ("form", None), ("phase", "trial_ready"), ("ranking", None), ("control", "resume"),
        ("rejected", "malformed_json"), ("questionnaire", None), ("presence", "driving"),
        ("log", "away_repeat"), ("log", "interrupted"),
    ]  # fmt: skip
    assert events[9]["present"] is False
    away = events[10]
    assert (away["trial_id"], away["attempt"]) == ("B1-T02", 1)
    assert "shown again as attempt 2" in away["message"]
    ranking = events[5]
    assert ranking["ground_truth"] == ["o2", "o1"]  # most important first
    assert ranking["importance"] == {"o1": 0.25, "o2": 0.75}
    assert [events[1]["ok"], events[6]["ok"]] == [True, False]
    assert events[8]["answers"] == {"Q1": 6, "Q2": 2}
    interrupted = events[-1]
    assert (interrupted["trial_id"], interrupted["attempt"]) == ("B1-T02", 1)
    assert "B1-T02 (attempt 1)" in interrupted["message"]
    assert {e["participant"] for e in events} == {"P001"}
    assert events[0]["t"] == 1.0 and events[0]["received_at"] == 1_797_933_600.0


def test_a_session_never_resumed_has_nothing_to_rebuild(tmp_path: Path) -> None:
    lines = [json.dumps(r) + "\n" for r in RECORDS if r["kind"] != "session_resumed"]
    (tmp_path / "events.jsonl").write_text("".join(lines))
    assert recorded_events(tmp_path, "P001") == []
    assert recorded_events(tmp_path / "absent", "P001") == []
