"""The session state machine fed with raw frame text through the codec, no event loop."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from study.recording.errors import RecordValidationError
from study.recording.folders import example_info
from study.recording.writer import SessionRecorder
from study.sansio.codec import Codec
from study.sansio.controls import ControlAction
from study.sansio.plan import PlannedTrial
from study.sansio.records import (
    BeginTrial,
    DemographicsRecord,
    EndTrial,
    EventRecord,
    FinishSession,
    FreeformRecord,
    QuestionnaireRecord,
)
from study.sansio.session import (
    CONSENT_PENDING,
    Phase,
    Session,
    SessionContext,
    resumed_state,
)
from study.scoring import ranking_tau
from tests.server.helpers import DEMOGRAPHICS, ScriptedHeadset, context, fresh, play


def until_type(kind: str, nth: int = 1) -> Any:
    seen = {"n": 0}

    def stop(message: dict[str, Any]) -> bool:
        seen["n"] += message["type"] == kind
        return seen["n"] >= nth

    return stop


def test_a_whole_session_runs_in_order_and_is_recorded(ctx: SessionContext, codec: Codec) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset)
    assert session.state.phase is Phase.DONE
    assert [m["type"] for m in log.messages if m["type"] == "error"] == []
    ends = log.of(EndTrial)
    planned = [item for item in ctx.plan.items if isinstance(item, PlannedTrial)]
    assert len(ends) == len(planned) == 2 + 4 * 2
    assert [m["trial_id"] for m in log.messages if m["type"] == "trial"] == [
        t.trial_id for t in planned
    ]
    assert len(log.of(DemographicsRecord)) == 1 and len(log.of(FreeformRecord)) == 1
    assert [q.block["block"] for q in log.of(QuestionnaireRecord)] == [1, 2, 3, 4]
    assert log.of(FinishSession) == [FinishSession("completed")]
    # a questionnaire follows each block's last trial
    kinds = [m["type"] for m in log.messages if m["type"] in ("trial", "questionnaire_form")]
    assert kinds == ["trial"] * 4 + [
        "questionnaire_form",
        *(["trial"] * 2 + ["questionnaire_form"]) * 3,
    ]


def test_the_drive_lasts_the_protocols_steps_and_ground_truth_is_the_last(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset, until=until_type("questionnaire_form"))
    for end, ranking in zip(log.of(EndTrial), headset.rankings, strict=True):
        steps = end.steps
        assert [s["step"] for s in steps] == list(range(ctx.drive_steps)) == list(range(30))
        assert end.outcome["importance"] == pytest.approx(steps[-1]["importance"])
        ranks = [ranking.index(o) + 1 for o in ctx.plan.trials[0].object_ids]
        expected = ranking_tau(ranks, end.outcome["importance"])
        assert end.outcome["tau"] == pytest.approx(expected, nan_ok=True)
        assert end.outcome["status"] == "completed" and end.outcome["ranking"] == ranking
        assert end.outcome["response_time_s"] == pytest.approx(
            end.outcome["t_confirmed"] - end.outcome["t_drive_end"] - ctx.protocol.timing.hold_s
        )
    halts = [i for i, m in enumerate(log.messages) if m["type"] == "halt"]
    assert all(log.messages[i - 1]["type"] == "step" for i in halts)
    assert all(log.messages[i - 1]["step"] == 29 for i in halts)


def test_attributions_are_sent_only_when_the_condition_shows_them(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset)
    condition_of = {}
    for message in log.messages:
        if message["type"] == "trial":
            condition_of[message["trial_id"]] = message["visualisation"]["xai"]
        if message["type"] == "step":
            shown = condition_of[message["trial_id"]]
            assert (message["g_star"] is not None) == shown
            assert (message["importance"] is not None) == shown
    assert set(condition_of.values()) == {True, False}


def _advance_to(
    session: Session, codec: Codec, headset: ScriptedHeadset, kind: str
) -> dict[str, Any]:
    log = play(session, codec, headset, until=until_type(kind))
    return log.messages[-1]


def test_a_resent_event_is_acknowledged_not_applied_twice(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    form = _advance_to(session, codec, headset, "demographics_form")
    (frame,) = headset.respond(form)
    first = session.receive(codec.decode(frame), 1.0)
    assert len([r for r in first.records if isinstance(r, DemographicsRecord)]) == 1
    again = session.receive(codec.decode(frame), 2.0)
    assert again.records == ()
    assert again.wire_messages == ({"type": "ack", "ack": 1, "duplicate": 1},)
    assert session.state.phase is Phase.INSTRUCTIONS


def test_a_resent_state_gets_its_original_step_and_is_not_recorded_twice(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    drive = _advance_to(session, codec, headset, "drive")
    (state0,) = headset.respond(drive)
    reply = session.receive(codec.decode(state0), 1.0).wire_messages
    resent = session.receive(codec.decode(state0), 1.1).wire_messages
    assert resent[0]["type"] == "ack" and resent[0]["duplicate"] == json.loads(state0)["seq"]
    assert resent[1:] == reply
    assert session.state.trial is not None and len(session.state.trial.steps) == 1


def test_an_event_in_the_wrong_state_is_refused_naming_the_state(
    ctx: SessionContext, codec: Codec
) -> None:
    session, _ = fresh(ctx)
    result = session.receive(
        codec.decode('{"type": "a_press", "seq": 1, "trial_id": "T1", "attempt": 1}'), 1.0
    )
    (error,) = result.wire_messages
    assert error["type"] == "error" and error["code"] == "wrong_state"
    assert error["state"] == "demographics" and "'demographics'" in error["reason"]
    assert error["reply_to"] == 1
    assert [r.kind for r in result.records if isinstance(r, EventRecord)] == ["rejected"]
    assert session.state.phase is Phase.DEMOGRAPHICS
    # the refused event used its seq; the session goes on with the next one
    headset = ScriptedHeadset()
    headset.seq = 1
    form = play(session, codec, headset, until=until_type("demographics_form")).messages[-1]
    (frame,) = headset.respond(form)
    assert session.receive(codec.decode(frame), 2.0).wire_messages[0]["type"] == "instructions"


def test_a_gap_in_seq_is_out_of_order_and_not_consumed(ctx: SessionContext, codec: Codec) -> None:
    session, _ = fresh(ctx)
    result = session.receive(codec.decode('{"type": "instructions_done", "seq": 5}'), 1.0)
    assert (
        result.wire_messages[0]["code"] == "out_of_order"
        and "expected seq is 1" in result.wire_messages[0]["reason"]
    )
    assert session.state.last_seq == 0


def _at_ranking(
    ctx: SessionContext, codec: Codec
) -> tuple[Session, ScriptedHeadset, dict[str, Any]]:
    session, headset = fresh(ctx)
    halt = _advance_to(session, codec, headset, "halt")
    return session, headset, halt


def _ranking_frame(headset: ScriptedHeadset, ranking: list[str], **changes: Any) -> str:
    assert headset.trial is not None
    body = {
        "type": "ranking",
        "trial_id": headset.trial["trial_id"],
        "attempt": headset.trial["attempt"],
        "ranking": ranking,
        "revisions": 0,
        "response_time_s": 2.0,
        **changes,
    }
    return headset.event(body)


@pytest.mark.parametrize(
    ("ranking", "changes", "code"),
    [
        (["o1", "o1", "o3", "o4", "o5"], {}, "invalid_ranking"),
        (["o1", "o2", "o3", "o4"], {}, "invalid_ranking"),
        (["o1", "o2", "o3", "o4", "o9"], {}, "unknown_object"),
        (["o1", "o2", "o3", "o4", "o5"], {"attempt": 2}, "wrong_trial"),
        (["o1", "o2", "o3", "o4", "o5"], {"trial_id": "B9-T01"}, "wrong_trial"),
    ],
)
def test_bad_rankings_are_refused_and_the_trial_waits(
    ctx: SessionContext, codec: Codec, ranking: list[str], changes: dict[str, Any], code: str
) -> None:
    session, headset, _ = _at_ranking(ctx, codec)
    result = session.receive(codec.decode(_ranking_frame(headset, ranking, **changes)), 9.0)
    assert result.wire_messages[0]["code"] == code and result.wire_messages[0]["state"] == "ranking"
    assert not any(isinstance(r, EndTrial) for r in result.records)
    good = session.receive(
        codec.decode(_ranking_frame(headset, ["o5", "o4", "o3", "o2", "o1"])), 10.0
    )
    assert any(isinstance(r, EndTrial) for r in good.records)


def _state_frame(headset: ScriptedHeadset, **changes: Any) -> str:
    body = json.loads(headset.state_message())
    headset.seq -= 1
    body.update(changes)
    body["seq"] = headset.seq + 1
    headset.seq += 1
    return json.dumps(body)


@pytest.mark.parametrize(
    ("changes", "code"),
    [
        ({"step": 3}, "wrong_step"),
        ({"attempt": 7}, "wrong_trial"),
        ({"goal": {"x": 99.0, "y": 0.0}}, "goal_mismatch"),
        ({"hit_ids": ["o7"] * 360}, "unknown_object"),
    ],
)
def test_bad_states_are_refused_and_the_drive_continues(
    ctx: SessionContext, codec: Codec, changes: dict[str, Any], code: str
) -> None:
    session, headset = fresh(ctx)
    drive = _advance_to(session, codec, headset, "drive")
    headset.respond({"type": "drive", **{k: drive[k] for k in ("next_step", "pose")}})
    headset.seq -= 1
    result = session.receive(codec.decode(_state_frame(headset, **changes)), 5.0)
    assert result.wire_messages[0]["code"] == code and result.wire_messages[0]["state"] == "driving"
    ok = session.receive(codec.decode(_state_frame(headset)), 5.1)
    assert ok.wire_messages[0]["type"] == "step" and ok.wire_messages[0]["step"] == 0


def test_form_answers_are_checked_against_the_protocol(ctx: SessionContext, codec: Codec) -> None:
    session, headset = fresh(ctx)
    _advance_to(session, codec, headset, "demographics_form")
    for answers in (
        {"age": 24},
        {
            "age": 300,
            "gender": "woman",
            "vision": "normal",
            "experience_arvr": 1,
            "experience_robotics": 1,
            "experience_ai": 1,
        },
    ):
        result = session.receive(
            codec.decode(headset.event({"type": "demographics", "answers": answers})), 1.0
        )
        assert result.wire_messages[0]["code"] == "invalid_answer"
    assert session.state.phase is Phase.DEMOGRAPHICS


def test_the_session_and_the_recorder_refuse_bad_answers_in_the_same_words(
    ctx: SessionContext, codec: Codec, tmp_path: Path
) -> None:
    """One validator (study.forms): the headset's error is the recorder's refusal."""
    session, headset = fresh(ctx)
    form = _advance_to(session, codec, headset, "questionnaire_form")
    q = ctx.protocol.questionnaire
    answers = {**dict.fromkeys(q.item_ids, q.scale.min), q.item_ids[-1]: q.scale.max + 3}
    frame = headset.event({"type": "questionnaire", "block": form["block"], "answers": answers})
    (error,) = session.receive(codec.decode(frame), 1.0).wire_messages
    assert error["code"] == "invalid_answer" and q.item_ids[-1] in error["reason"]
    recorder = SessionRecorder.open(tmp_path, "demo", "P001", info=example_info())
    keys = {"block": form["block"], "condition": form["condition"], "xai": True, "lidar": True}
    with pytest.raises(RecordValidationError) as refused:
        recorder.record_questionnaire(keys, answers, q)
    recorder.close()
    assert str(refused.value) == f"questionnaire of block {form['block']}: {error['reason']}"


def test_pause_refuses_events_and_resume_restores_the_phase(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    drive = _advance_to(session, codec, headset, "drive")
    paused = session.control("pause", 3.0, reason="strap")
    assert paused.wire_messages[0] == {
        "type": "paused",
        "reason": "strap",
        "reason_code": "experimenter",
        "ack": session.state.last_seq,
    }
    (state0,) = headset.respond(drive)
    refused = session.receive(codec.decode(state0), 3.5)
    assert (
        refused.wire_messages[0]["code"] == "wrong_state"
        and refused.wire_messages[0]["state"] == "paused"
    )
    resumed = session.control("resume", 4.0)
    assert [m["type"] for m in resumed.wire_messages] == ["trial", "drive"]
    assert resumed.wire_messages[1]["next_step"] == 0
    assert session.state.phase is Phase.DRIVING


def test_repeat_records_the_attempt_and_presents_the_trial_again(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    drive = _advance_to(session, codec, headset, "drive")
    (state0,) = headset.respond(drive)
    session.receive(codec.decode(state0), 3.0)
    refused = session.control(ControlAction.REPEAT, 3.1)
    assert refused.refusal is not None and refused.refusal.code == "reason_required"
    result = session.control(ControlAction.REPEAT, 3.2, reason="pressed A by mistake")
    (end,) = [r for r in result.records if isinstance(r, EndTrial)]
    assert end.outcome["status"] == "repeated" and len(end.steps) == 1
    (begin,) = [r for r in result.records if isinstance(r, BeginTrial)]
    assert begin.keys["attempt"] == 2 and begin.keys["trial_index"] == 1
    trial = result.wire_messages[0]
    assert trial["type"] == "trial" and trial["attempt"] == 2 and trial["trial_id"] == "T1"
    control_log = [r for r in result.records if isinstance(r, EventRecord) and r.kind == "control"]
    assert control_log[0].payload["reason"] == "pressed A by mistake"


def test_skip_and_abort(ctx: SessionContext, codec: Codec) -> None:
    session, headset = fresh(ctx)
    _advance_to(session, codec, headset, "trial")
    skipped = session.control("skip", 2.0, reason="tracking lost")
    assert [r.outcome["status"] for r in skipped.records if isinstance(r, EndTrial)] == ["skipped"]
    assert skipped.wire_messages[0]["trial_id"] == "T2"
    aborted = session.control("abort", 3.0, reason="participant unwell")
    assert [r.outcome["status"] for r in aborted.records if isinstance(r, EndTrial)] == ["aborted"]
    assert FinishSession("aborted") in aborted.records
    assert aborted.wire_messages[0]["type"] == "aborted" and session.state.phase is Phase.ABORTED
    after = session.control("pause", 4.0)
    assert after.refusal is not None and "'aborted'" in after.refusal.reason


def test_the_abort_reason_stays_with_the_experimenter(ctx: SessionContext, codec: Codec) -> None:
    """The headset gets a neutral text; the experimenter's reason is in the event log."""
    session, headset = fresh(ctx)
    _advance_to(session, codec, headset, "trial")
    reason = "UX test: abort from console"
    aborted = session.control("abort", 3.0, reason=reason)
    [message] = [m for m in aborted.wire_messages if m["type"] == "aborted"]
    assert "UX test" not in message["reason"] and "experimenter" in message["reason"]
    [logged] = [r for r in aborted.records if isinstance(r, EventRecord) and r.kind == "control"]
    assert logged.payload["reason"] == reason
    assert session.state.abort_reason == reason  # the ledger and the console keep it too
    [again] = session.receive(codec.decode('{"type": "ready"}'), 4.0).wire_messages
    assert again == {**message, "ack": again["ack"]}  # a reconnect gets the same neutral text


def test_control_in_the_wrong_state_names_it(ctx: SessionContext) -> None:
    session = Session(ctx)
    session.start(0.0)
    result = session.control("repeat", 1.0, reason="why not")
    assert result.refusal is not None and result.refusal.code == "wrong_state"
    assert "'demographics'" in result.refusal.reason
    assert session.control("resume", 1.0).refusal is not None
    note = session.control("note", 1.0, note="participant asked about the goal")
    assert note.refusal is None and note.records[0].kind == "control"


def test_a_session_waits_for_consent_before_its_first_item(codec: Codec) -> None:
    ctx = context(trials_per_block=2, require_consent=True)
    session = Session(ctx)
    started = session.start(0.0)
    assert session.state.phase is Phase.CONSENT
    assert started.wire_messages == (
        {"type": "paused", "reason": CONSENT_PENDING, "reason_code": "consent", "ack": 0},
    )
    assert [r.payload["phase"] for r in started.records if isinstance(r, EventRecord)] == [
        "consent"
    ]
    # Nothing is shown or accepted before consent: the form is refused, naming the phase.
    form = ScriptedHeadset().event({"type": "demographics", "answers": DEMOGRAPHICS})
    early = session.receive(codec.decode(form), 0.5)
    assert (
        early.wire_messages[0]["code"] == "wrong_state"
        and early.wire_messages[0]["state"] == "consent"
    )
    assert not any(isinstance(r, DemographicsRecord) for r in early.records)
    for action in ("pause", "resume"):
        refused = session.control(action, 0.6)
        assert refused.refusal is not None and refused.refusal.code == "wrong_state"
    confirmed = session.control("consent", 1.0, note="signed form 0042")
    assert confirmed.refusal is None and session.state.consent_confirmed
    control = next(r for r in confirmed.records if isinstance(r, EventRecord))
    assert (control.kind, control.payload["action"], control.payload["note"]) == (
        "control", "consent", "signed form 0042"
    )  # fmt: skip
    assert [m["type"] for m in confirmed.wire_messages] == ["demographics_form"]
    assert session.state.phase is Phase.DEMOGRAPHICS
    again = session.control("consent", 1.1)
    assert again.refusal is not None and "already confirmed" in again.refusal.reason


def test_declined_consent_aborts_the_session_before_anything_is_recorded() -> None:
    session = Session(context(require_consent=True))
    session.start(0.0)
    aborted = session.control("abort", 1.0, reason="participant declined consent")
    assert FinishSession("aborted") in aborted.records
    assert not any(isinstance(r, BeginTrial | EndTrial) for r in aborted.records)
    assert session.state.phase is Phase.ABORTED


def test_a_resumed_session_waits_for_consent_only_if_none_was_recorded() -> None:
    ctx = context(require_consent=True)
    first = ctx.plan.items[0]
    for recorded, phase in ((True, Phase.INSTRUCTIONS), (False, Phase.CONSENT)):
        state = resumed_state(
            ctx, lambda item: item is first, lambda t: 1, consent_confirmed=recorded
        )
        session = Session(ctx, state)
        session.start(2.0)
        assert session.state.phase is phase
    assert session.control("consent", 3.0).wire_messages[0]["type"] == "instructions"


def test_resume_starts_at_the_first_unfinished_item_with_the_next_attempt(
    ctx: SessionContext,
) -> None:
    trials = ctx.plan.trials
    finished = {id(trials[0]), id(trials[1]), id(ctx.plan.items[0]), id(ctx.plan.items[1])}
    state = resumed_state(
        ctx,
        lambda item: id(item) in finished,
        lambda t: 2 if t is trials[2] else 1,
        consent_confirmed=False,  # the context does not require it
    )
    session = Session(ctx, state)
    result = session.start(5.0)
    assert session.state.phase is Phase.TRIAL_READY
    trial = result.wire_messages[0]
    assert (trial["trial_id"], trial["attempt"]) == (trials[2].trial_id, 2)


def test_a_second_a_press_in_the_same_attempt_changes_nothing(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    trial = _advance_to(session, codec, headset, "trial")
    (press,) = headset.respond(trial)
    session.receive(codec.decode(press), 1.0)
    (again,) = headset.respond(trial)
    result = session.receive(codec.decode(again), 1.2)
    assert result.wire_messages == ({"type": "ack", "ack": json.loads(again)["seq"]},)
    assert session.state.phase is Phase.DRIVING and session.state.trial is not None
    assert session.state.trial.next_step == 0
    stale = headset.event({"type": "a_press", "trial_id": "T1", "attempt": 9})
    assert session.receive(codec.decode(stale), 1.3).wire_messages[0]["code"] == "wrong_trial"


def test_heartbeats_are_acknowledged_and_show_the_round_trip_to_the_console(
    ctx: SessionContext, codec: Codec
) -> None:
    session, _ = fresh(ctx)
    plain = session.receive(codec.decode('{"type": "heartbeat", "t": 2.0}'), 1.0)
    timed = session.receive(codec.decode('{"type": "heartbeat", "t": 3.0, "rtt_ms": 4.5}'), 2.0)
    assert plain.wire_messages[0] == {"type": "heartbeat_ack", "ack": 0, "t": 2.0, "server_t": 1.0}
    assert plain.notices == ({"kind": "heartbeat"},)
    assert timed.notices == ({"kind": "heartbeat", "latency_ms": 4.5},)
    assert session.state.phase is Phase.DEMOGRAPHICS


def test_a_trial_cut_short_by_a_crash_is_recorded_with_its_shown_and_start_times(
    ctx: SessionContext, codec: Codec, tmp_path: Any
) -> None:
    from study.recording.folders import example_info
    from study.recording.reader import read_table
    from study.recording.writer import SessionRecorder
    from study.sansio.records import apply_records

    session, headset = fresh(ctx)
    recorder = SessionRecorder.open(tmp_path, "test", "P001", info=example_info())
    log = play(session, codec, headset, until=until_type("step", 3))
    apply_records(recorder, log.records, ctx.protocol)
    progress = session.state.trial
    assert progress is not None and progress.t_start is not None
    del recorder  # the server dies mid-drive

    SessionRecorder.open(tmp_path, "test", "P001", resume=True).close()
    rows = read_table(tmp_path / "test" / "P001", "trials").to_pylist()
    [aborted] = [r for r in rows if r["status"] == "aborted"]
    assert (aborted["t_shown"], aborted["t_start"]) == (progress.t_shown, progress.t_start)
    assert aborted["t_drive_end"] is None


def test_a_flood_of_rejected_frames_is_counted_not_logged_row_by_row(
    ctx: SessionContext, codec: Codec
) -> None:
    from study.sansio.session import REJECTIONS_LOGGED_PER_CODE

    session, headset = fresh(ctx)
    log = play(session, codec, headset, until=until_type("trial"))
    records = []
    for i in range(5_000):
        records += session.receive(codec.decode("{not json"), 1.0).records
        ahead = json.dumps({"type": "instructions_done", "seq": 10_000 + i})
        result = session.receive(codec.decode(ahead), 1.0)
        assert result.wire_messages[0]["code"] == "out_of_order"  # every frame is still answered
        records += result.records
    rejected = [r for r in records if isinstance(r, EventRecord) and r.kind == "rejected"]
    by_code = {
        code: sum(r.payload["code"] == code for r in rejected)
        for code in ("malformed_json", "out_of_order")
    }
    assert by_code == {
        "malformed_json": REJECTIONS_LOGGED_PER_CODE,
        "out_of_order": REJECTIONS_LOGGED_PER_CODE,
    }

    rest = play(session, codec, headset, until=until_type("trial", 2))
    [counts] = [
        r for r in rest.records if isinstance(r, EventRecord) and r.kind == "rejected_counts"
    ]
    assert counts.payload["totals"] == {"malformed_json": 5_000, "out_of_order": 5_000}
    assert counts.payload["since_last_report"] == counts.payload["totals"]
    later = play(session, codec, headset)
    assert not [
        r for r in later.records if isinstance(r, EventRecord) and r.kind == "rejected_counts"
    ]
    assert later.messages[-1]["type"] == "done" and log.messages
