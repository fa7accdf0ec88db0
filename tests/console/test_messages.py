"""The console's sans-I/O wire format: control parsing, event preparation, access rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from study.console.errors import ControlRequestError
from study.console.messages import (
    ControlRequest,
    SetupRequest,
    console_event,
    control_reply,
    parse_control,
    parse_request,
    same_origin,
    sector_rays,
    token_matches,
)
from study.console.view import ConsoleView
from study.errors import StudyError
from study.nav import World
from study.nav.sensing import pool_sectors
from study.protocol import default_nav_settings
from study.sansio.controls import (
    CONTROL_ACTIONS,
    MAX_TEXT_CHARS,
    NEEDS_REASON,
    SETUP_ACTIONS,
    ControlAction,
    control_vocabulary,
)
from tests.console.fake_hub import make_scene


def frame(**fields: object) -> str:
    return json.dumps({"kind": "control", **fields})


def test_parse_control_keeps_action_reason_note_and_request_id() -> None:
    request = parse_control(frame(action="repeat", reason="  sneezed  ", request_id=3))
    assert request == ControlRequest(action="repeat", reason="sneezed", note=None, request_id=3)
    assert parse_control(frame(action="note", note="adjusted strap")).note == "adjusted strap"
    assert parse_control(frame(action="pause")).reason is None


@pytest.mark.parametrize("action", ["repeat", "skip", "abort"])
@pytest.mark.parametrize("reason", [None, "", "   "])
def test_actions_that_change_the_record_need_a_reason(action: str, reason: str | None) -> None:
    with pytest.raises(ControlRequestError, match="needs a reason"):
        parse_control(frame(action=action, reason=reason))


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("not json", "must be JSON"),
        (json.dumps(["control"]), "may only send"),
        (json.dumps({"kind": "state", "action": "pause"}), "may only send"),
        (frame(action="reboot"), "unknown action 'reboot'"),
        (frame(action="note"), "needs the note"),
        (frame(action="pause", reason=5), "reason must be a text"),
        (frame(action="pause", request_id=True), "request_id"),
        (frame(action="note", note="x" * (MAX_TEXT_CHARS + 1)), "longer than"),
    ],
)
def test_malformed_control_frames_are_refused_with_the_reason(text: str, problem: str) -> None:
    with pytest.raises(ControlRequestError, match=problem) as caught:
        parse_control(text)
    assert isinstance(caught.value, StudyError)


def test_setup_frames_propose_or_start_a_participant() -> None:
    text = json.dumps(
        {"kind": "setup", "action": "start", "study": " pilot ", "participant": 7, "request_id": 2}
    )
    assert parse_request(text) == SetupRequest("start", "pilot", "7", 2)
    assert parse_request(json.dumps({"kind": "setup", "action": "propose"})) == SetupRequest(
        "propose"
    )
    assert parse_request(frame(action="pause")) == ControlRequest("pause")
    reply = control_reply(SetupRequest("propose", request_id=4), ok=True, proposal={"number": 7})
    assert reply == {
        "kind": "setup_result",
        "request_id": 4,
        "action": "propose",
        "ok": True,
        "error": None,
        "proposal": {"number": 7},
    }


@pytest.mark.parametrize(
    ("fields", "problem"),
    [
        ({"action": "begin"}, "unknown setup action 'begin'"),
        ({"action": "start", "study": ["a"]}, "study must be a text"),
        ({"action": "start", "participant": 1.5}, "participant must be a text"),
        ({"action": "start", "participant": True}, "participant must be a text"),
        ({"action": "start", "request_id": [1]}, "request_id"),
        ({"action": "abort", "participant": "P003", "reason": "  "}, "needs a reason"),
    ],
)
def test_malformed_setup_frames_are_refused_with_the_reason(
    fields: dict[str, object], problem: str
) -> None:
    with pytest.raises(ControlRequestError, match=problem):
        parse_request(json.dumps({"kind": "setup", **fields}))


def test_sector_rays_are_the_rays_min_pooling_keeps() -> None:
    scene = make_scene(3)
    world = World(scene, default_nav_settings())
    scan = world.scan(scene.start)
    rays = sector_rays(scan.distances.tolist(), 15)
    assert len(rays) == 15
    # Each kept ray's distance is its sector's pooled minimum (study.nav.sensing.pool_sectors).
    np.testing.assert_allclose([d for _, d in rays], pool_sectors(scan.distances, 15))
    # ... and lies inside its sector: sector k is centred on ray 24 k.
    for k, (ray, _) in enumerate(rays):
        offset = (ray - 24 * k + 180) % 360 - 180
        assert -12 <= offset <= 11


def test_console_event_adds_sector_rays_only_to_steps_with_a_scan() -> None:
    step = {"kind": "step", "distances": [6.0] * 360, "g_star": [0.0] * 15}
    prepared = console_event(step)
    assert len(prepared["sector_rays"]) == 15 and "sector_rays" not in step
    assert "sector_rays" not in console_event({"kind": "step", "g_star": [0.0] * 15})
    assert console_event({"kind": "log", "message": "x"}) == {"kind": "log", "message": "x"}
    assert sector_rays([1.0] * 359, 15) == []


def test_token_matches_only_the_exact_token() -> None:
    assert token_matches("abc", "abc")
    assert not token_matches("abc", None)
    assert not token_matches("abc", "abd")
    assert not token_matches("abc", "")


def test_same_origin_refuses_pages_of_other_sites() -> None:
    assert same_origin(None, "127.0.0.1:8765")
    assert same_origin("http://127.0.0.1:8765", "127.0.0.1:8765")
    assert not same_origin("http://127.0.0.1:9999", "127.0.0.1:8765")
    assert not same_origin("http://evil.example", "127.0.0.1:8765")
    assert not same_origin("null", "127.0.0.1:8765")


def test_consent_goes_to_the_hub_as_its_own_action() -> None:
    consent = parse_control(frame(action="consent"))
    assert (consent.action, consent.reason, consent.note) == ("consent", None, None)
    skip = parse_control(frame(action="skip", reason="r"))
    assert (skip.action, skip.reason, skip.note) == ("skip", "r", None)


def required_fields(action: str) -> dict[str, str]:
    """What the vocabulary says ``action`` needs, filled in."""
    vocabulary = control_vocabulary()
    fields = {"reason": "why"} if action in vocabulary["needs_reason"] else {}
    fields |= {"note": "text"} if action in vocabulary["needs_note"] else {}
    return fields | ({"device_id": "quest-b"} if action in vocabulary["needs_device"] else {})


@pytest.mark.parametrize("action", CONTROL_ACTIONS)
def test_the_console_accepts_exactly_the_servers_vocabulary(action: str) -> None:
    """Every action of study.sansio.controls passes with what it needs, and fails without it."""
    assert parse_control(frame(action=action, **required_fields(action))).action == action
    if required_fields(action):
        with pytest.raises(ControlRequestError, match="needs"):
            parse_control(frame(action=action))


def test_allow_names_the_device_the_experimenter_picked() -> None:
    """An Allow without a device would go to whoever knocked last: refused, saying why."""
    allowed = parse_control(frame(action="allow_takeover", device_id="quest-b"))
    assert allowed.device_id == "quest-b"
    with pytest.raises(ControlRequestError, match="'allow_takeover' needs device_id"):
        parse_control(frame(action="allow_takeover"))


def test_the_vocabulary_the_page_receives_is_the_servers() -> None:
    vocabulary = json.loads(json.dumps(control_vocabulary()))
    assert vocabulary["actions"] == [*(a.value for a in ControlAction), "allow_takeover"]
    assert set(vocabulary["needs_reason"]) == {a.value for a in NEEDS_REASON}
    assert vocabulary["setup_actions"] == list(SETUP_ACTIONS)
    assert vocabulary["max_text_chars"] == MAX_TEXT_CHARS
    snapshot = ConsoleView().snapshot(None, {"sessions": []})
    assert snapshot["controls"] == vocabulary
