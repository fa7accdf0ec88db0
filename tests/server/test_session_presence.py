"""The presence rule (protocol 1.5.0): a drive or hold the participant left is seen again.

The sans-I/O session fed with frame text through the codec; the scripted headset plays
the participant, and presence frames are sent where each test says.
"""

from __future__ import annotations

import json
from typing import Any

import pytest

from study.sansio.codec import Codec
from study.sansio.records import BeginTrial, EndTrial, EventRecord
from study.sansio.session import Phase, Session, SessionContext, Transition
from tests.server.helpers import PlayLog, ScriptedHeadset, fresh, play

AWAY = {"in_vr": False, "visible": True}
BACK = {"in_vr": True, "visible": True}


def presence(**fields: Any) -> str:
    return json.dumps({"type": "presence", **fields})


def ready(**presence_fields: Any) -> str:
    body: dict[str, Any] = {"type": "ready"}
    if presence_fields:
        body["presence"] = presence_fields
    return json.dumps(body)


def answer(
    session: Session, codec: Codec, headset: ScriptedHeadset, frame: str, t: float, log: PlayLog
) -> Transition:
    """One frame in; the records and messages kept in ``log``."""  # fmt: skip
    result = session.receive(codec.decode(frame), t)
    log.records.extend(result.records)
    log.messages.extend(result.wire_messages)
    return result


def until_states(n: int) -> Any:
    """Stop after the ``n``-th step reply."""
    seen = {"n": 0}

    def stop(message: dict[str, Any]) -> bool:
        seen["n"] += message["type"] == "step"
        return seen["n"] >= n

    return stop


def test_an_app_that_reports_no_presence_records_what_was_seen_as_unknown(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset, until=lambda m: m["type"] == "questionnaire_form")
    outcomes = [end.outcome for end in log.of(EndTrial)]
    assert outcomes and all(o["status"] == "completed" for o in outcomes)
    assert {o["seen_drive_fraction"] for o in outcomes} == {None}
    assert {o["seen_hold_fraction"] for o in outcomes} == {None}


def test_a_present_participant_sees_every_drive_and_hold_whole(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(
        session, codec, headset, presence=BACK, until=lambda m: m["type"] == "questionnaire_form"
    )
    outcomes = [end.outcome for end in log.of(EndTrial)]
    assert outcomes and {o["seen_drive_fraction"] for o in outcomes} == {1.0}
    assert {o["seen_hold_fraction"] for o in outcomes} == {1.0}


def test_leaving_vr_mid_drive_holds_the_trial_and_repeats_it_on_return(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset, presence=BACK, until=until_states(12))
    trial_id = log.messages[-1]["trial_id"]
    t = 10.0
    left = answer(session, codec, headset, presence(**AWAY), t, log)
    (paused,) = left.wire_messages
    assert paused["type"] == "paused" and paused["reason_code"] == "away"
    assert session.state.phase is Phase.PAUSED and session.state.paused_from is Phase.TRIAL_READY
    (cut,) = [r for r in left.records if isinstance(r, EndTrial)]
    assert cut.outcome["status"] == "repeated"
    assert cut.outcome["seen_drive_fraction"] == pytest.approx(12 / ctx.drive_steps)
    assert cut.outcome["seen_hold_fraction"] == 0.0
    assert len(cut.steps) == 12
    (begun,) = [r for r in left.records if isinstance(r, BeginTrial)]
    assert begun.keys["attempt"] == 2
    assert [r.kind for r in left.records if isinstance(r, EventRecord)][:2] == [
        "presence",
        "away_repeat",
    ]
    assert {"kind": "presence"}.items() <= left.notices[0].items()
    # the console learns why the session waits, and which attempt it holds
    kinds = [(n["kind"], n.get("code") or n.get("phase")) for n in left.notices]
    assert ("log", "away_repeat") in kinds
    (held,) = [n for n in left.notices if n["kind"] == "phase"]
    assert (held["phase"], held["reason_code"], held["attempt"]) == ("paused", "away", 2)
    # no more steps while away: the next state of attempt 1 is refused, nothing recorded
    stale = answer(session, codec, headset, headset.state_message(), t + 0.1, log)
    assert stale.wire_messages[0]["code"] == "wrong_state"
    assert not [r for r in stale.records if not isinstance(r, EventRecord)]
    # the participant is back: attempt 2 is shown and runs to its ranking, seen whole
    back = answer(session, codec, headset, presence(**BACK), t + 5.0, log)
    (shown,) = back.wire_messages
    assert (shown["type"], shown["trial_id"], shown["attempt"]) == ("trial", trial_id, 2)
    assert any(n["kind"] == "trial" for n in back.notices)
    rest = play_from(session, codec, headset, shown, t + 5.0)
    ends = [e for e in rest.of(EndTrial) if e.outcome.get("status") == "completed"]
    assert ends[0].outcome["seen_drive_fraction"] == 1.0
    assert ends[0].outcome["seen_hold_fraction"] == 1.0


def play_from(
    session: Session, codec: Codec, headset: ScriptedHeadset, message: dict[str, Any], t: float
) -> PlayLog:
    """Go on with the scripted headset from one server ``message`` to the next trial's end."""
    log = PlayLog()
    outbox = list(headset.respond(message))
    while outbox:
        t += 0.05
        result = session.receive(codec.decode(outbox.pop(0)), t)
        log.records.extend(result.records)
        for reply in result.wire_messages:
            log.messages.append(reply)
            t += headset.wait_before(reply)
            if reply["type"] in ("questionnaire_form", "trial"):
                return log
            outbox.extend(headset.respond(reply))
    return log


def test_leaving_during_the_hold_repeats_the_trial_with_the_hold_part_seen(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset, presence=BACK, until=lambda m: m["type"] == "halt")
    halted = session.state.trial
    assert halted is not None and halted.t_drive_end is not None
    left = answer(session, codec, headset, presence(**AWAY), halted.t_drive_end + 0.25, log)
    (cut,) = [r for r in left.records if isinstance(r, EndTrial)]
    assert cut.outcome["status"] == "repeated"
    assert cut.outcome["seen_drive_fraction"] == 1.0
    assert cut.outcome["seen_hold_fraction"] == pytest.approx(0.25 / ctx.protocol.timing.hold_s)
    assert left.wire_messages[0]["reason_code"] == "away"


def test_leaving_after_the_hold_or_in_a_questionnaire_changes_nothing(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset, presence=BACK, until=lambda m: m["type"] == "halt")
    halt = log.messages[-1]
    t = session.state.trial.t_drive_end + ctx.protocol.timing.hold_s + 0.5  # type: ignore[union-attr, operator]
    left = answer(session, codec, headset, presence(**AWAY), t, log)
    assert [m["type"] for m in left.wire_messages] == ["ack"]
    assert session.state.phase is Phase.RANKING
    (ranking,) = headset.respond(halt)
    ranked = answer(session, codec, headset, ranking, t + 1.0, log)
    (done,) = [r for r in ranked.records if isinstance(r, EndTrial)]
    assert done.outcome["status"] == "completed" and done.outcome["seen_hold_fraction"] == 1.0
    # the next trial waits for the participant: it is entered held
    assert session.state.phase is Phase.PAUSED and session.state.pause_code == "away"
    back = answer(session, codec, headset, presence(**BACK), t + 2.0, log)
    assert back.wire_messages[0]["type"] == "trial" and back.wire_messages[0]["attempt"] == 1


def test_a_reload_mid_drive_reports_the_participant_away_with_ready(
    ctx: SessionContext, codec: Codec
) -> None:
    """The page reloaded on the 2-D screen: its ``ready`` says out of VR, the drive is cut."""
    session, headset = fresh(ctx)
    log = play(session, codec, headset, presence=BACK, until=until_states(5))
    reloaded = answer(session, codec, headset, ready(**AWAY), 9.0, log)
    assert [m["type"] for m in reloaded.wire_messages] == ["paused"]
    (cut,) = [r for r in reloaded.records if isinstance(r, EndTrial)]
    assert cut.outcome["seen_drive_fraction"] == pytest.approx(5 / ctx.drive_steps)
    # a plain reconnect still in VR goes on with the drive, as before
    session, headset = fresh(ctx)
    play(session, codec, headset, presence=BACK, until=until_states(5))
    resumed = session.receive(codec.decode(ready(**BACK)), 9.0)
    assert [m["type"] for m in resumed.wire_messages] == ["trial", "drive"]
    assert not [r for r in resumed.records if isinstance(r, EndTrial)]


def test_a_hidden_page_in_desktop_mode_is_away_and_in_vr_null_is_present(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    play(session, codec, headset, presence={"in_vr": None, "visible": True}, until=until_states(3))
    assert session.state.phase is Phase.DRIVING
    left = session.receive(codec.decode(presence(in_vr=None, visible=False)), 5.0)
    assert left.wire_messages[0]["reason_code"] == "away"


def test_an_a_press_waits_while_the_participant_is_away(ctx: SessionContext, codec: Codec) -> None:
    session, headset = fresh(ctx)
    log = play(session, codec, headset, presence=BACK, until=lambda m: m["type"] == "trial")
    trial = log.messages[-1]
    session.receive(codec.decode(presence(**AWAY)), 1.0)
    assert session.state.phase is Phase.PAUSED
    (press,) = headset.respond(trial)
    refused = session.receive(codec.decode(press), 1.1)
    assert refused.wire_messages[0]["code"] == "wrong_state"
    back = session.receive(codec.decode(presence(**BACK)), 2.0)
    assert back.wire_messages[0]["type"] == "trial" and back.wire_messages[0]["attempt"] == 1
    assert not [r for r in back.records if isinstance(r, (EndTrial, BeginTrial))]


def test_the_experimenter_can_run_on_while_the_participant_is_away(
    ctx: SessionContext, codec: Codec
) -> None:
    """Resume in an ``away`` hold: the trial runs (a headset whose presence sensing fails),
    and its record says it was not seen."""
    session, headset = fresh(ctx)
    play(session, codec, headset, presence=BACK, until=lambda m: m["type"] == "trial")
    session.receive(codec.decode(presence(**AWAY)), 1.0)
    resumed = session.control("resume", 2.0)
    (trial,) = resumed.wire_messages
    assert trial["type"] == "trial" and session.state.presence_override
    log = play_from(session, codec, headset, trial, 2.0)
    (end,) = [e for e in log.of(EndTrial)]
    assert end.outcome["status"] == "completed"
    assert end.outcome["seen_drive_fraction"] == 0.0 and end.outcome["seen_hold_fraction"] == 0.0


def test_an_experimenter_pause_is_kept_when_the_participant_returns(
    ctx: SessionContext, codec: Codec
) -> None:
    session, headset = fresh(ctx)
    play(session, codec, headset, presence=BACK, until=until_states(4))
    session.control("pause", 1.0, reason="strap")
    left = session.receive(codec.decode(presence(**AWAY)), 1.5)
    assert [m["type"] for m in left.wire_messages] == ["ack"]
    assert not [r for r in left.records if isinstance(r, EndTrial)]
    # resumed while the participant is still away: the drive they left is repeated
    resumed = session.control("resume", 2.0)
    assert [m["type"] for m in resumed.wire_messages] == ["paused"]
    assert [r.outcome["status"] for r in resumed.records if isinstance(r, EndTrial)] == ["repeated"]
    back = session.receive(codec.decode(presence(**BACK)), 3.0)
    assert back.wire_messages[0]["attempt"] == 2
