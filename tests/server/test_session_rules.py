"""The rules of headset protocol 1.3.0 on the sans-I/O session: seq, reply_to, pose, lidar, hold.

Each test here failed before 1.3.0: a relaunched app's answers were swallowed as
``duplicate``, ``out_of_order`` had ``reply_to: null``, a pose 5 m off the path
was recorded, a ranking before the hold was recorded with a negative response
time, and an integral demographics answer (``30.0``) was refused.
"""

from __future__ import annotations

import json
from typing import Any

import pytest

from study.nav.geometry import Pose
from study.sansio.codec import Codec
from study.sansio.records import DemographicsRecord, EndTrial, QuestionnaireRecord
from study.sansio.session import Phase, Session, SessionContext
from tests.server.helpers import (
    DEMOGRAPHICS,
    QUESTIONNAIRE,
    ScriptedHeadset,
    context,
    fresh,
    play,
)


def until(kind: str) -> Any:
    return lambda message: message["type"] == kind


def frame(body: dict[str, Any]) -> str:
    return json.dumps(body)


def ranking_body(headset: ScriptedHeadset, seq: int, ranking: list[str]) -> dict[str, Any]:
    assert headset.trial is not None
    return {
        "type": "ranking",
        "seq": seq,
        "trial_id": headset.trial["trial_id"],
        "attempt": headset.trial["attempt"],
        "ranking": ranking,
        "revisions": 0,
        "response_time_s": 1.5,
    }


# -- item 2: a relaunched app's answers are never swallowed ------------------------------------


def test_a_relaunched_app_that_restarts_at_seq_1_is_refused_seq_conflict_not_duplicate(
    ctx: SessionContext, codec: Codec
) -> None:
    """The app lost its state mid-ranking and numbers from 1 again: its ranking is not lost."""
    session, headset = fresh(ctx)
    halt = play(session, codec, headset, until=until("halt")).messages[-1]
    acked = session.state.last_seq
    t = halt_time(session) + 2.0
    stale = ranking_body(headset, 3, list(reversed(halt["object_ids"])))  # seq 3 was an a_press
    result = session.receive(codec.decode(frame(stale)), t)
    (error,) = result.wire_messages
    assert error["code"] == "seq_conflict" and error["reply_to"] == 3
    assert error["ack"] == acked and f"next seq is {acked + 1}" in error["reason"]
    assert session.state.phase is Phase.RANKING and session.state.last_seq == acked
    assert not any(isinstance(r, EndTrial) for r in result.records)
    # Numbered from ack + 1 (the 1.3.0 rule), the same ranking is applied.
    applied = session.receive(codec.decode(frame({**stale, "seq": acked + 1})), t + 0.1)
    assert any(isinstance(r, EndTrial) for r in applied.records)


def test_an_identical_resend_is_still_a_duplicate_and_its_content_is_compared_by_value(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    form = play(session, codec, headset, until=until("demographics_form")).messages[-1]
    (sent,) = headset.respond(form)
    session.receive(codec.decode(sent), 1.0)
    body = json.loads(sent)
    # the same answers in another key order and with 24.0 for 24: the same event
    reordered = {**body, "answers": dict(reversed(list(body["answers"].items())))}
    reordered["answers"]["age"] = float(reordered["answers"]["age"])
    again = session.receive(codec.decode(frame(reordered)), 2.0)
    assert again.wire_messages == ({"type": "ack", "ack": 1, "duplicate": 1},)
    changed = session.receive(
        codec.decode(frame({**body, "answers": {**body["answers"], "age": 25}})), 3.0
    )
    assert (
        changed.wire_messages[0]["code"] == "seq_conflict" and changed.records[0].kind == "rejected"
    )


def test_a_resent_seq_of_a_rejected_frame_with_other_content_is_a_conflict(
    ctx: SessionContext, codec: Codec
) -> None:
    session, _ = fresh(ctx)
    session.receive(codec.decode('{"type": "instructions_done", "seq": 1, "extra": 1}'), 1.0)
    assert session.state.last_seq == 1  # the schema violation used up seq 1
    result = session.receive(
        codec.decode(frame({"type": "demographics", "seq": 1, "answers": DEMOGRAPHICS})), 2.0
    )
    assert result.wire_messages[0]["code"] == "seq_conflict"
    assert session.state.phase is Phase.DEMOGRAPHICS


# -- item 7: reply_to and which errors use up a seq ---------------------------------------------


@pytest.mark.parametrize(
    ("text", "code", "reply_to", "uses_seq"),
    [
        ('{"type": "instructions_done", "seq": 5}', "out_of_order", 5, False),
        ('{"type": "instructions_done", "seq": 1}', "wrong_state", 1, True),
        ('{"type": "instructions_done", "seq": 1.0}', "wrong_state", 1, True),
        ('{"type": "instructions_done", "seq": 1, "x": 0}', "schema_violation", 1, True),
        ('{"type": "instructions_done", "seq": 2, "x": 0}', "schema_violation", 2, False),
        ('{"type": "instructions_done", "seq": "1"}', "schema_violation", None, False),
        ('{"type": "heartbeat"}', "schema_violation", None, False),
        ("[1, 2]", "malformed_json", None, False),
    ],
)
def test_reply_to_is_the_frames_seq_and_only_the_next_expected_seq_is_used_up(
    ctx: SessionContext, codec: Codec, text: str, code: str, reply_to: int | None, uses_seq: bool
) -> None:
    session, _ = fresh(ctx)  # phase demographics, next expected seq 1
    (error,) = session.receive(codec.decode(text), 1.0).wire_messages
    assert (error["code"], error["reply_to"]) == (code, reply_to)
    assert error["ack"] == session.state.last_seq == (1 if uses_seq else 0)


# -- item 4: the pose and the lidar are checked -------------------------------------------------


def at_drive(ctx: SessionContext, codec: Codec) -> tuple[Session, ScriptedHeadset]:
    session, headset = fresh(ctx)
    drive = play(session, codec, headset, until=until("drive")).messages[-1]
    headset.respond(drive)  # puts the scripted headset at the drive's pose
    headset.seq -= 1  # the state it built is not sent
    return session, headset


def state_body(headset: ScriptedHeadset) -> dict[str, Any]:
    body = json.loads(headset.state_message())
    return body


@pytest.mark.parametrize(
    ("change", "code"),
    [
        (lambda b: b["pose"].update(x=b["pose"]["x"] + 5.0), "pose_mismatch"),
        (lambda b: b["pose"].update(y=b["pose"]["y"] + 0.03), "pose_mismatch"),
        (lambda b: b["pose"].update(yaw=b["pose"]["yaw"] + 0.05), "pose_mismatch"),
        (lambda b: b.update(distances=b["distances"][::-1]), "lidar_mismatch"),
        (lambda b: b.update(hit_ids=[None] * 360), "lidar_mismatch"),
        (
            lambda b: b["distances"].__setitem__(hit_ray(b), b["distances"][hit_ray(b)] - 0.05),
            "lidar_mismatch",
        ),
    ],
)
def test_a_state_off_the_servers_kinematics_or_lidar_is_refused(
    ctx: SessionContext, codec: Codec, change: Any, code: str
) -> None:
    session, headset = at_drive(ctx, codec)
    body = state_body(headset)
    change(body)
    result = session.receive(codec.decode(frame(body)), 5.0)
    (error,) = result.wire_messages
    assert error["code"] == code and error["reply_to"] == body["seq"]
    assert session.state.trial is not None and session.state.trial.steps == ()
    # the same step, as the headset should have sent it, goes on (the rejected one used its seq)
    good = {**state_body(headset), "seq": body["seq"] + 1}
    assert session.receive(codec.decode(frame(good)), 5.1).wire_messages[0]["type"] == "step"


def hit_ray(body: dict[str, Any]) -> int:
    return next(i for i, hit in enumerate(body["hit_ids"]) if hit is not None)


def test_a_pose_within_the_tolerance_and_rounded_distances_are_accepted(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = at_drive(ctx, codec)
    assert headset.pose is not None and headset.world is not None
    headset.pose = Pose(headset.pose.x + 0.014, headset.pose.y - 0.014, headset.pose.yaw + 0.019)
    body = state_body(headset)  # the lidar cast at the (slightly off) reported pose
    body["distances"] = [round(d, 2) for d in body["distances"]]  # cm: within 0.01 m
    (reply,) = session.receive(codec.decode(frame(body)), 5.0).wire_messages
    assert reply["type"] == "step"


def test_an_app_with_a_clockwise_yaw_is_refused_at_its_first_turning_step(codec: Codec) -> None:
    """A headset that turns the wrong way finds out in its first trial (training T1)."""
    ctx = context(trials_per_block=1)

    class ClockwiseHeadset(ScriptedHeadset):
        def respond(self, message: dict[str, Any]) -> list[str]:
            if message["type"] == "step":
                velocity = message["velocity"]
                message = {**message, "velocity": {**velocity, "omega": -velocity["omega"]}}
            return super().respond(message)

    session = Session(ctx)
    session.start(0.0)
    log = play(session, codec, ClockwiseHeadset(), until=until("error"))
    error = log.messages[-1]
    assert error["code"] in ("pose_mismatch", "lidar_mismatch") and "step" in error["reason"]
    assert session.state.trial is not None and session.state.item == 2  # training trial T1


# -- item 5: the hold is enforced, response times are never negative ---------------------------


def halt_time(session: Session) -> float:
    assert session.state.trial is not None and session.state.trial.t_drive_end is not None
    return session.state.trial.t_drive_end


@pytest.mark.parametrize("clock_speed", [1.0, 4.0])
def test_a_ranking_before_the_hold_is_too_early_uses_its_seq_and_the_next_one_counts(
    codec: Codec, clock_speed: float
) -> None:
    ctx = context(trials_per_block=1, clock_speed=clock_speed)
    session, headset = fresh(ctx)
    halt = play(session, codec, headset, until=until("halt")).messages[-1]
    hold = halt["hold_s"] / clock_speed
    early_at = halt_time(session) + 0.9 * hold
    order = list(reversed(halt["object_ids"]))
    early = ranking_body(headset, session.state.last_seq + 1, order)
    (error,) = session.receive(codec.decode(frame(early)), early_at).wire_messages
    assert error["code"] == "too_early" and error["reply_to"] == early["seq"]
    assert error["ack"] == early["seq"]  # it used up its seq
    assert session.state.phase is Phase.RANKING
    late = session.receive(
        codec.decode(frame({**early, "seq": early["seq"] + 1})), halt_time(session) + hold
    )
    (end,) = [r for r in late.records if isinstance(r, EndTrial)]
    assert end.outcome["response_time_s"] == 0.0
    assert end.outcome["t_hold_end"] == pytest.approx(halt_time_of(end) + hold)


def halt_time_of(end: EndTrial) -> float:
    return float(end.outcome["t_drive_end"])


def test_every_response_time_of_a_whole_session_is_non_negative(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset)
    times = [e.outcome["response_time_s"] for e in log.of(EndTrial)]
    assert len(times) == 10 and min(times) >= 0.0
    assert [m for m in log.messages if m["type"] == "error"] == []


# -- item 10: integral numbers are integers, paused says why ------------------------------------


def test_integral_numbers_are_integers_everywhere_and_fractions_are_refused(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    play(session, codec, headset, until=until("demographics_form"))
    answers = {**DEMOGRAPHICS, "age": 30.0, "experience_ai": 4.0}
    result = session.receive(
        codec.decode(frame({"type": "demographics", "seq": 1.0, "answers": answers})), 1.0
    )
    (record,) = [r for r in result.records if isinstance(r, DemographicsRecord)]
    assert record.answers["age"] == 30 and type(record.answers["age"]) is int
    assert type(record.answers["experience_ai"]) is int
    headset.seq = 1
    log = play(session, codec, headset, until=until("questionnaire_form"))
    form = log.messages[-1]
    seq = session.state.last_seq + 1
    likert = {k: float(v) for k, v in QUESTIONNAIRE.items()}
    half = {**likert, "Q1": 4.5}
    body = {"type": "questionnaire", "seq": seq, "block": form["block"], "answers": half}
    (error,) = session.receive(codec.decode(frame(body)), 50.0).wire_messages
    assert error["code"] == "schema_violation" and "Q1" in error["reason"]
    body = {**body, "seq": seq + 1, "answers": likert}
    recorded = session.receive(codec.decode(frame(body)), 51.0)
    (q,) = [r for r in recorded.records if isinstance(r, QuestionnaireRecord)]
    assert all(type(v) is int for v in q.answers.values())


def test_paused_carries_a_machine_readable_reason_code(codec: Codec) -> None:
    ctx = context(trials_per_block=1, require_consent=True)
    session = Session(ctx)
    (waiting,) = session.start(0.0).wire_messages
    assert waiting["reason_code"] == "consent"
    session.control("consent", 1.0)
    (paused,) = session.control("pause", 2.0, reason="strap").wire_messages
    assert (paused["reason_code"], paused["reason"]) == ("experimenter", "strap")
    session.control("resume", 3.0)
    (full,) = session.control(
        "pause", 4.0, reason="disk full", reason_code="disk_full"
    ).wire_messages
    assert full["reason_code"] == "disk_full"


@pytest.mark.parametrize("bad", [0.0, -1.0, float("inf"), float("nan")])
def test_a_clock_speed_must_be_a_positive_number(bad: float) -> None:
    from study.server.launch import ServeError, check_clock_speed

    with pytest.raises(ServeError, match="--clock-speed"):
        check_clock_speed(bad)
    assert check_clock_speed(20) == 20.0
