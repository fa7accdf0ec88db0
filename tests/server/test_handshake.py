"""The handshake, sans I/O: ``accept(hello, sessions, config)`` -> a welcome or a refusal.

No socket and no event loop: each rule of protocol section 2 (version, token, the
session pick, the session secret, the grace window after a drop, the console's
Allow) is one call on plain data.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from study.sansio.handshake import (
    DEVICE_BUSY_REASON,
    MIN_TOKEN_CHARS,
    SESSION_GRACE_S,
    Accepted,
    Approval,
    Refusal,
    ServerConfig,
    SessionLink,
    SessionTiming,
    accept,
    new_token,
    read_hello,
    token_problem,
)
from study.sansio.messages import (
    PROTOCOL_VERSION,
    ErrorCode,
    Hello,
    InstructionsDone,
    ProtocolViolation,
    RefusalCode,
)
from study.sansio.outgoing import Refused, ServerError
from study.sansio.schema_checks import server_validator

TOKEN = "pairing-token-123"
CONFIG = ServerConfig(token=TOKEN)
TIMING = SessionTiming("study", 10.0, 30, 1.0, 360, 6.0, 1.0, 0.2)


def link(**changes: Any) -> SessionLink:
    base = SessionLink(participant="P001", session_id="study/P001/ab12", ack=0, timing=TIMING)
    return dataclasses.replace(base, **changes)


def hello(**changes: Any) -> Hello:
    base = Hello(PROTOCOL_VERSION, "app", "quest-a", TOKEN)
    return dataclasses.replace(base, **changes)


def decide(h: Hello, *sessions: SessionLink, now: float = 100.0, **kw: Any) -> Accepted | Refusal:
    secrets = iter(f"fresh-secret-{i:04d}xxxx" for i in range(100))
    return accept(
        h, sessions, CONFIG, connection_id="c1", now=now, new_secret=lambda: next(secrets), **kw
    )


def test_the_first_headset_of_a_session_is_welcomed_with_a_fresh_secret() -> None:
    decision = decide(hello(), link())
    assert isinstance(decision, Accepted)
    assert decision.secret == "fresh-secret-0000xxxx" and not decision.replaces
    assert decision.previous_device is None and not decision.resumed
    wire = decision.welcome.to_wire()
    assert wire["type"] == "welcome" and wire["session_secret"] == decision.secret
    assert list(server_validator("welcome").iter_errors(wire)) == []
    assert decision.secret not in repr(decision.welcome)  # never shown in a log line


@pytest.mark.parametrize(
    ("changes", "code"),
    [
        ({"token": "wrong-token-456"}, RefusalCode.BAD_TOKEN),
        ({"protocol_version": "2.0.0"}, RefusalCode.VERSION_MISMATCH),
        ({"protocol_version": "1.99.0"}, RefusalCode.VERSION_MISMATCH),
        ({"protocol_version": "one"}, RefusalCode.HELLO_REQUIRED),
        ({"participant": "P009"}, RefusalCode.NO_SESSION),
    ],
)
def test_version_token_and_pick_refuse_before_the_takeover_rules(
    changes: dict[str, Any], code: RefusalCode
) -> None:
    decision = decide(hello(**changes), link())
    assert isinstance(decision, Refusal) and decision.code is code
    assert list(server_validator("refused").iter_errors(decision.message.to_wire())) == []


def test_before_any_session_a_console_server_says_not_started() -> None:
    decision = decide(hello(), waiting_for_console=True)
    assert isinstance(decision, Refusal) and decision.code is RefusalCode.NOT_STARTED


def test_the_secret_lets_the_same_app_back_in_and_replaces_a_half_open_link() -> None:
    held = link(connected=True, device_id="quest-a", secret="the-secret-of-p001")
    decision = decide(hello(session_id=held.session_id, session_secret="the-secret-of-p001"), held)
    assert isinstance(decision, Accepted)
    assert decision.replaces and decision.resumed and decision.secret == "the-secret-of-p001"


@pytest.mark.parametrize("secret", [None, "a-guessed-secret-0000"])
def test_another_device_without_the_secret_is_refused_and_told_no_device_id(
    secret: str | None,
) -> None:
    held = link(connected=True, device_id="quest-a", secret="the-secret-of-p001")
    # it even knows the session id and the connected device's id: not enough
    for device in ("quest-b", "quest-a"):
        decision = decide(
            hello(device_id=device, session_id=held.session_id, session_secret=secret), held
        )
        assert isinstance(decision, Refusal) and decision.code is RefusalCode.DEVICE_BUSY
        assert decision.reason == DEVICE_BUSY_REASON and "quest" not in decision.reason
        assert (decision.knock, decision.participant) == (device, "P001")


def test_a_knock_during_a_link_blip_does_not_get_the_session() -> None:
    dropped = link(device_id="quest-a", secret="the-secret-of-p001", dropped_at=99.5)
    stranger = decide(hello(device_id="quest-b"), dropped, now=100.0)
    assert isinstance(stranger, Refusal) and stranger.code is RefusalCode.DEVICE_BUSY
    own = decide(hello(session_secret="the-secret-of-p001"), dropped, now=100.0)
    assert isinstance(own, Accepted) and not own.replaces


def test_the_same_device_without_its_secret_is_welcomed_only_within_the_grace_window() -> None:
    dropped = link(device_id="quest-a", secret="the-secret-of-p001", dropped_at=100.0)
    within = decide(hello(), dropped, now=100.0 + SESSION_GRACE_S)
    assert isinstance(within, Accepted) and within.secret == "the-secret-of-p001"
    late = decide(hello(), dropped, now=100.0 + SESSION_GRACE_S + 0.01)
    assert isinstance(late, Refusal) and late.code is RefusalCode.DEVICE_BUSY
    # a wrong secret is never excused, not even within the window
    wrong = decide(hello(session_secret="a-guessed-secret-0000"), dropped, now=100.0)
    assert isinstance(wrong, Refusal)


def test_the_device_the_console_allowed_takes_over_with_a_new_secret() -> None:
    held = link(
        connected=True,
        device_id="quest-a",
        secret="the-secret-of-p001",
        approval=Approval("quest-b", until=400.0),
    )
    other = decide(hello(device_id="quest-c"), held)
    assert isinstance(other, Refusal)  # the approval names its device
    allowed = decide(hello(device_id="quest-b"), held)
    assert isinstance(allowed, Accepted) and allowed.allowed and allowed.replaces
    assert allowed.previous_device == "quest-a" and allowed.secret != "the-secret-of-p001"
    expired = decide(hello(device_id="quest-b"), held, now=400.01)
    assert isinstance(expired, Refusal) and expired.code is RefusalCode.DEVICE_BUSY


def test_a_newer_minor_is_judged_by_its_version_before_its_schema() -> None:
    unknown_field = ProtocolViolation(ErrorCode.SCHEMA_VIOLATION, "hello: at 'extra': no")
    refusal = read_hello(unknown_field, "1.99.0")
    assert isinstance(refusal, Refusal) and refusal.code is RefusalCode.VERSION_MISMATCH
    refusal = read_hello(InstructionsDone(seq=1), None)
    assert isinstance(refusal, Refusal) and refusal.code is RefusalCode.HELLO_REQUIRED


def test_a_generated_token_never_begins_with_a_dash_and_short_tokens_are_refused() -> None:
    tokens = [new_token() for _ in range(2000)]  # 1 in 64 began with '-' before
    assert not [t for t in tokens if t.startswith("-")]
    assert all(token_problem(t) is None for t in tokens)
    short = token_problem("abc")
    assert short is not None and f"at least {MIN_TOKEN_CHARS}" in short and "3 characters" in short
    assert token_problem("-" + "a" * 15) is not None


def test_the_typed_server_messages_are_what_the_schemas_say() -> None:
    """Welcome, refused and error are typed like the headset's messages; each frame is valid."""
    error = ServerError(4, ErrorCode.INTERNAL_ERROR, "the server failed", "driving", 5)
    assert error.to_wire() == {
        "type": "error",
        "ack": 4,
        "code": "internal_error",
        "reason": "the server failed",
        "state": "driving",
        "reply_to": 5,
    }
    assert list(server_validator("error").iter_errors(error.to_wire())) == []
    replaced = Refused(RefusalCode.REPLACED, "a newer connection took over this session")
    assert list(server_validator("refused").iter_errors(replaced.to_wire())) == []
