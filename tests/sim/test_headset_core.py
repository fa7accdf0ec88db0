"""The virtual headset's sans-I/O core against scripted server messages (no sockets)."""

from __future__ import annotations

import json
import math
import time
from typing import Any

import jsonschema
import numpy as np
import pytest

from study.nav.worlds import random_scene
from study.protocol import load_protocol
from study.sansio.codec import SCHEMAS_DIR
from study.sim.errors import HeadsetRefusedError
from study.sim.headset import Absence, HeadsetCore, Send
from study.sim.participant import SimulatedParticipant, load_model

PROTOCOL = load_protocol()
SCHEMAS = SCHEMAS_DIR / "headset"
IN_VR = {"in_vr": True, "visible": True}


def check_schema(message: dict[str, Any]) -> None:
    """Every message the virtual headset sends matches the protocol's own JSON Schema."""
    schema = json.loads((SCHEMAS / f"{message['type']}.json").read_text())
    jsonschema.validate(message, schema)


def sent(core: HeadsetCore, sends: list[Send]) -> list[dict[str, Any]]:
    messages = [core.emit(s.message) if s.event else s.message for s in sends]
    for message in messages:
        check_schema(message)
    return messages


def make_core() -> HeadsetCore:
    person = SimulatedParticipant.create(load_model(), seed=1, number=7)
    return HeadsetCore(person, protocol=PROTOCOL)


def welcome(
    session_id: str = "demo/P007/1", *, resumed: bool = False, ack: int = 0, version: str = "1.5.0"
) -> dict:
    return {
        "type": "welcome", "ack": ack, "session_id": session_id, "resumed": resumed,
        "protocol_version": version, "server_version": "0.1.0", "study": "demo",
        "participant": "P007", "connection_id": "c1", "policy_hz": 10.0, "drive_steps": 30,
        "hold_s": 1.0, "lidar_rays": 360, "lidar_range_m": 6.0, "heartbeat_s": 1.0,
        "timeout_s": 10.0, "max_frame_bytes": 65536,
    }  # fmt: skip


def trial_message(xai: bool = True, lidar: bool = True, attempt: int = 1) -> dict[str, Any]:
    scene = random_scene(np.random.default_rng(4), n_obstacles=5).to_dict()
    return {
        "type": "trial", "ack": 2, "trial_id": "B1-T03", "attempt": attempt, "phase": "study",
        "block": 1, "trial_in_block": 3, "trial_index": 3, "condition": "XAI+Lidar",
        "visualisation": {"xai": xai, "lidar": lidar}, "drive_steps": 30, "policy_hz": 10.0,
        "hold_s": 1.0,
        "scenario": {**scene, "id": "s17", "observer": {"x": -1.0, "y": 2.0, "yaw": 0.0}},
    }  # fmt: skip


def step_reply(step: int, attempt: int = 1) -> dict[str, Any]:
    return {
        "type": "step", "ack": 2 + step, "trial_id": "B1-T03", "attempt": attempt, "step": step,
        "action": [0.2, 0.0], "velocity": {"v": 0.3, "omega": 0.1},
        "g_star": [0.0] * 15, "importance": {"o1": 0.9, "o2": 0.0, "o3": 0.4, "o4": 0.1, "o5": 0.2},
    }  # fmt: skip


def test_a_trial_from_a_press_to_ranking_over_the_protocol() -> None:
    core = make_core()
    assert core.hello("tok", "P007")["session_id"] is None
    check_schema(core.hello("tok", "P007"))
    assert [m["type"] for m in sent(core, core.handle(welcome()))] == ["ready"]
    trial = trial_message()
    (press,) = sent(core, core.handle(trial))
    assert press == {"type": "a_press", "seq": 1, "trial_id": "B1-T03", "attempt": 1}
    start = trial["scenario"]["start"]
    drive = {"type": "drive", "ack": 1, "trial_id": "B1-T03", "attempt": 1, "next_step": 0,
             "pose": start}  # fmt: skip
    (state,) = sent(core, core.handle(drive))
    assert state["step"] == 0 and len(state["distances"]) == 360 and len(state["hit_ids"]) == 360
    x, y, yaw = start["x"], start["y"], start["yaw"]
    for step in range(30):
        replies = sent(core, core.handle(step_reply(step)))
        # the core integrates the server's velocity with the protocol's Euler step
        x, y = x + 0.3 * math.cos(yaw) * 0.1, y + 0.3 * math.sin(yaw) * 0.1
        yaw = math.remainder(yaw + 0.1 * 0.1, 2 * math.pi)
        if step < 29:
            (state,) = replies
            assert state["step"] == step + 1
            assert state["pose"]["x"] == pytest.approx(x) and state["pose"]["y"] == pytest.approx(y)
        else:
            assert replies == []
    halt = {"type": "halt", "ack": core.next_seq - 1, "trial_id": "B1-T03", "attempt": 1,
            "hold_s": 1.0, "object_ids": ["o1", "o2", "o3", "o4", "o5"]}  # fmt: skip
    (ranking,) = sent(core, core.handle(halt))
    assert sorted(ranking["ranking"]) == ["o1", "o2", "o3", "o4", "o5"]
    assert core.handle(halt) == []  # the ranking is waiting for its ack: not answered twice


def test_a_resent_step_reply_is_not_applied_twice() -> None:
    core = make_core()
    sent(core, core.handle(welcome()))
    trial = trial_message()
    sent(core, core.handle(trial))
    drive = {"type": "drive", "ack": 1, "trial_id": "B1-T03", "attempt": 1, "next_step": 0,
             "pose": trial["scenario"]["start"]}  # fmt: skip
    sent(core, core.handle(drive))
    (first,) = sent(core, core.handle(step_reply(0)))
    assert core.handle(step_reply(0)) == []
    assert first["step"] == 1


def test_reconnect_resends_exactly_the_unacknowledged_events() -> None:
    core = make_core()
    sent(core, core.handle(welcome()))
    for _ in range(3):
        core.emit({"type": "instructions_done"})
    messages = sent(core, core.handle(welcome(resumed=True, ack=1)))
    assert [m.get("seq") for m in messages] == [2, 3, None]
    assert messages[-1] == {"type": "ready", "presence": IN_VR}
    assert core.stats.resent == 2


def test_a_restarted_server_session_restarts_the_sequence() -> None:
    core = make_core()
    sent(core, core.handle(welcome()))
    core.emit({"type": "instructions_done"})
    messages = sent(core, core.handle(welcome("demo/P007/2", resumed=False, ack=0)))
    assert messages == [{"type": "ready", "presence": IN_VR}]
    assert core.emit({"type": "instructions_done"})["seq"] == 1


def test_the_participant_sees_importance_only_when_the_server_sends_it() -> None:
    """Without XAI the server sends importance null; the ranking must not change with it."""
    rankings = []
    for importance in ({"o1": 1.0}, {"o5": 1.0}):
        core = make_core()
        sent(core, core.handle(welcome()))
        trial = trial_message(xai=False, lidar=False)
        sent(core, core.handle(trial))
        sent(core, core.handle({"type": "drive", "ack": 1, "trial_id": "B1-T03", "attempt": 1,
                                "next_step": 0, "pose": trial["scenario"]["start"]}))  # fmt: skip
        for step in range(30):
            reply = {**step_reply(step), "g_star": None, "importance": None}
            sent(core, core.handle(reply))
        assert core.trial is not None and core.trial.importance is None
        halt = {"type": "halt", "ack": 33, "trial_id": "B1-T03", "attempt": 1, "hold_s": 1.0,
                "object_ids": ["o1", "o2", "o3", "o4", "o5"]}  # fmt: skip
        rankings.append(sent(core, core.handle(halt))[0]["ranking"])
        del importance
    assert rankings[0] == rankings[1]


def test_forms_are_answered_within_the_protocol() -> None:
    core = make_core()
    sent(core, core.handle(welcome()))
    fields = [
        {"id": f.id, "label": f.label, "type": f.type}
        | (
            {"min": f.min, "max": f.max}
            if f.type == "integer"
            else {"choices": list(f.choices or ())}
        )
        for f in PROTOCOL.demographics
    ]
    (demographics,) = sent(
        core, core.handle({"type": "demographics_form", "ack": 0, "fields": fields})
    )
    assert set(demographics["answers"]) == {f.id for f in PROTOCOL.demographics}
    items = [{"id": i.id, "text": i.text} for i in PROTOCOL.questionnaire.items]
    form = {"type": "questionnaire_form", "ack": 1, "block": 2, "condition": "Lidar",
            "scale": {"min": 1, "max": 7, "labels": []}, "items": items}  # fmt: skip
    (answers,) = sent(core, core.handle(form))
    assert answers["block"] == 2 and set(answers["answers"]) == set(PROTOCOL.questionnaire.item_ids)
    questions = [{"id": q.id, "text": q.text} for q in PROTOCOL.freeform]
    (freeform,) = sent(
        core, core.handle({"type": "freeform_form", "ack": 2, "questions": questions})
    )
    assert set(freeform["answers"]) == {"FQ1", "FQ2"}
    core.handle({"type": "done", "ack": 3})
    assert core.finished == "done"


def test_a_final_refusal_raises_and_a_replacement_does_not() -> None:
    core = make_core()
    assert core.handle({"type": "refused", "code": "replaced", "reason": "newer connection"}) == []
    with pytest.raises(HeadsetRefusedError, match="bad_token"):
        core.handle({"type": "refused", "code": "bad_token", "reason": "wrong token"})


def test_heartbeats_report_the_last_measured_round_trip() -> None:
    core = make_core()
    first = core.heartbeat(10.0)
    assert first == {"type": "heartbeat", "t": 10.0}
    core.handle({"type": "heartbeat_ack", "ack": 0, "t": time.monotonic() - 0.004, "server_t": 1.0})
    second = core.heartbeat(11.0)
    assert 4.0 <= second["rtt_ms"] < 1000.0
    check_schema(first)
    check_schema(second)


def test_the_back_off_is_the_one_the_welcome_says() -> None:
    core = make_core()
    assert core.reconnect_delays_s == (0.5, 1.0, 2.0)  # a 1.3 server says none
    core.handle({**welcome(), "reconnect_delays_s": [0.25, 4.0]})
    assert core.reconnect_delays_s == (0.25, 4.0)


def _driving(core: HeadsetCore) -> dict[str, Any]:
    """Welcome, trial, A press and drive: the core has sent the state of step 0."""
    sent(core, core.handle(welcome()))
    trial = trial_message()
    sent(core, core.handle(trial))
    drive = {"type": "drive", "ack": 1, "trial_id": "B1-T03", "attempt": 1, "next_step": 0,
             "pose": trial["scenario"]["start"]}  # fmt: skip
    sent(core, core.handle(drive))
    return trial


def test_presence_goes_with_ready_and_on_every_change_and_not_for_an_older_app() -> None:
    core = make_core()
    assert sent(core, core.handle(welcome()))[-1]["presence"] == IN_VR
    assert sent(core, core.set_presence(in_vr=False, visible=True)) == [
        {"type": "presence", "in_vr": False, "visible": True}
    ]
    assert core.set_presence(in_vr=False, visible=True) == []  # no change, nothing sent
    old = HeadsetCore(core.person, protocol=PROTOCOL, reports_presence=False)
    assert sent(old, old.handle(welcome())) == [{"type": "ready"}]
    assert old.set_presence(in_vr=False, visible=True) == []
    # a 1.4 server is told nothing: its ready has no presence, the drive goes on while away
    older = make_core()
    assert sent(older, older.handle(welcome(version="1.4.0"))) == [{"type": "ready"}]
    assert older.set_presence(in_vr=False, visible=True) == []
    assert older.drives


def test_a_scripted_absence_leaves_vr_mid_drive_and_comes_back_once_held() -> None:
    person = SimulatedParticipant.create(load_model(), seed=1, number=7)
    core = HeadsetCore(person, protocol=PROTOCOL, absence=Absence("B1-T03", at_step=4, away_s=3.0))
    _driving(core)
    for step in range(3):
        assert [m["type"] for m in sent(core, core.handle(step_reply(step)))] == ["state"]
    # after the 4th step reply the participant leaves: presence, and no further state
    assert sent(core, core.handle(step_reply(3))) == [
        {"type": "presence", "in_vr": False, "visible": True}
    ]
    paused = {"type": "paused", "ack": 5, "reason": "away", "reason_code": "away"}
    (back,) = core.handle(paused)
    assert back.message == {"type": "presence", "in_vr": True, "visible": True}
    assert back.delay_s == 3.0 and not back.event
    # the trial's next attempt is a new trial for the headset: A is pressed again
    (press,) = sent(core, core.handle(trial_message(attempt=2)))
    assert (press["type"], press["attempt"]) == ("a_press", 2)
    assert core.handle(paused) == []  # the absence is scripted once
