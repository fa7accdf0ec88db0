"""The session as a state machine: one enum of phases and one transition function, no I/O.

:func:`transition` takes the session's fixed :class:`SessionContext`, its
current :class:`SessionState` and one event (a decoded headset message or
violation, or an experimenter :class:`Control`) and returns a
:class:`Transition`: the new state, the messages to send to the headset, the
records to write (:mod:`study.server.records`) and notices for the console.
Nothing is sent or written here; the server applies records before it sends
messages.

The phases follow the participant's plan (:mod:`study.server.plan`)::

    demographics -> instructions -> (trial_ready -> driving -> ranking) x 2 training
    -> 4 x ((trial_ready -> driving -> ranking) x 12 -> questionnaire) -> freeform -> done

with ``paused`` and ``aborted`` reachable by the experimenter. An event that
does not belong to the current phase is answered with a ``wrong_state`` error
naming the phase, logged, and not applied.

Every headset event carries a ``seq``; the state holds the highest one
processed and a fingerprint of every event processed, so a resend after a
reconnect (``seq <= last_seq``) is acknowledged as a duplicate and never
applied or recorded twice, and an event with another content under a seq
already used (an app that lost its state and restarted its numbering) is
refused with ``seq_conflict`` instead of being silently dropped.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from typing import Any
from typing import Protocol as TypingProtocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from study.forms import demographics_problem, freeform_problem, questionnaire_problem
from study.nav.geometry import NO_HIT, Pose
from study.nav.kinematics import unicycle_step
from study.nav.sensing import make_state
from study.nav.settings import NavSettings
from study.nav.world import World
from study.protocol import Protocol
from study.scoring import ranking_tau, ranks_of
from study.server.codec import (
    APress,
    ClientEvent,
    ClientMessage,
    DemographicsAnswers,
    ErrorCode,
    FreeformAnswers,
    Heartbeat,
    Hello,
    InstructionsDone,
    ProtocolViolation,
    QuestionnaireAnswers,
    RankingAnswer,
    Ready,
    StateReport,
    message_type,
)
from study.server.consistency import lidar_problem, pose_problem
from study.server.controls import NEEDS_REASON, ControlAction
from study.server.plan import FormItem, PlannedQuestionnaire, PlannedTrial, SessionPlan
from study.server.records import (
    BeginTrial,
    DemographicsRecord,
    EndTrial,
    EventRecord,
    FinishSession,
    FreeformRecord,
    QuestionnaireRecord,
    Record,
    TrialTime,
)

GOAL_TOLERANCE_M = 0.01
"""How far a state's reported goal may be from the scenario's."""

CONSENT_PENDING = "waiting for the experimenter to confirm consent"
PAUSE_CODES = ("consent", "experimenter", "disk_full", "takeover")
"""``paused.reason_code`` values (protocol 1.3.0): why the session is held."""
"""The ``paused`` reason a session is held with until consent is confirmed (SPEC 8 step 1)."""

Message = dict[str, Any]


class Phase(StrEnum):
    """The session's phases; ``error`` messages name them in ``state``."""

    CONSENT = "consent"
    DEMOGRAPHICS = "demographics"
    INSTRUCTIONS = "instructions"
    TRIAL_READY = "trial_ready"
    DRIVING = "driving"
    RANKING = "ranking"
    QUESTIONNAIRE = "questionnaire"
    FREEFORM = "freeform"
    PAUSED = "paused"
    DONE = "done"
    ABORTED = "aborted"


TRIAL_PHASES = frozenset({Phase.TRIAL_READY, Phase.DRIVING, Phase.RANKING})

EXPECTED: Mapping[Phase, str] = {
    Phase.CONSENT: "no events until the experimenter confirms consent",
    Phase.DEMOGRAPHICS: "a demographics event",
    Phase.INSTRUCTIONS: "instructions_done",
    Phase.TRIAL_READY: "a_press",
    Phase.DRIVING: "state events",
    Phase.RANKING: "a ranking",
    Phase.QUESTIONNAIRE: "a questionnaire event",
    Phase.FREEFORM: "a freeform event",
    Phase.PAUSED: "no events until the experimenter resumes",
    Phase.DONE: "no events: the session is complete",
    Phase.ABORTED: "no events: the session was aborted",
}


class StepExplanationLike(TypingProtocol):
    @property
    def action(self) -> NDArray[np.float32]: ...
    @property
    def velocity(self) -> tuple[float, float]: ...
    @property
    def g(self) -> NDArray[np.float32]: ...
    @property
    def g_star(self) -> NDArray[np.float32]: ...
    @property
    def degenerate(self) -> bool: ...
    @property
    def importance(self) -> NDArray[np.float32]: ...


class ExplainerLike(TypingProtocol):
    """The live path (:class:`study.xai.Explainer`)."""

    def explain(
        self, state: ArrayLike, distances: ArrayLike, hit_index: ArrayLike, n_objects: int
    ) -> StepExplanationLike: ...


@dataclass(frozen=True)
class SessionContext:
    """What stays fixed during a session run."""

    protocol: Protocol
    plan: SessionPlan
    explainer: ExplainerLike
    settings: NavSettings
    session_id: str
    require_consent: bool = True
    """Hold the session before its first item until the experimenter confirms consent."""
    clock_speed: float = 1.0
    """``xvr serve --clock-speed``: the headset's robot time runs K x real time, the hold
    lasts ``hold_s / K`` (tests and pilots; 1.0 in a study)."""

    @property
    def drive_steps(self) -> int:
        return self.protocol.timing.drive_steps


@dataclass(frozen=True)
class TrialProgress:
    """The attempt in progress: times, drive position and the steps so far."""

    attempt: int
    t_shown: float
    pose: Pose
    t_start: float | None = None
    t_drive_end: float | None = None
    next_step: int = 0
    steps: tuple[Mapping[str, Any], ...] = ()
    importance: tuple[float, ...] | None = None
    last_reply: tuple[int, tuple[Message, ...]] | None = None
    """The seq of the last state and the messages that answered it (resent on a duplicate)."""
    world: World | None = None
    """The trial's scene under the server's lidar (built at the first state)."""


@dataclass(frozen=True)
class SessionState:
    """Where the session is. ``item`` indexes the plan's items."""

    phase: Phase
    item: int
    last_seq: int = 0
    trial: TrialProgress | None = None
    paused_from: Phase | None = None
    pause_reason: str | None = None
    pause_code: str = "experimenter"
    """``paused.reason_code`` while paused (:data:`PAUSE_CODES`)."""
    abort_reason: str | None = None
    next_attempts: Mapping[str, int] = field(default_factory=dict)
    """Attempt number each trial gets when next presented (absent: 1)."""
    consent_confirmed: bool = False
    rejected: Mapping[str, int] = field(default_factory=dict)
    """Rejected frames of this server run per error code (logged one by one up to
    :data:`REJECTIONS_LOGGED_PER_CODE`)."""
    rejected_reported: Mapping[str, int] = field(default_factory=dict)
    """``rejected`` as of the last ``rejected_counts`` event."""
    fingerprints: dict[int, bytes] = field(default_factory=dict, repr=False, compare=False)
    """Per processed seq, a digest of the event (``b""`` for a rejected frame): how a resend
    is told from another event under the same seq. Append-only and shared by the states of a
    session (copying it per event would cost O(n)); an entry above ``last_seq`` is one rolled
    back and is overwritten when that seq is processed again."""


@dataclass(frozen=True)
class Received:
    """A decoded headset frame (or the violation decoding found), at session time ``t``."""

    message: ClientMessage | ProtocolViolation
    t: float


@dataclass(frozen=True)
class Control:
    """An experimenter action at session time ``t``."""

    action: ControlAction
    t: float
    reason: str | None = None
    note: str | None = None
    reason_code: str = "experimenter"
    """For ``pause``: the ``paused.reason_code`` the headset is sent (:data:`PAUSE_CODES`)."""


@dataclass(frozen=True)
class ControlRefusal:
    """Why an experimenter action was not applied."""

    code: str
    reason: str


SessionEvent = Received | Control


@dataclass(frozen=True)
class Transition:
    """The result of one event; apply ``records`` before sending ``messages``."""

    state: SessionState
    messages: tuple[Message, ...] = ()
    records: tuple[Record, ...] = ()
    notices: tuple[Message, ...] = ()
    violation: ProtocolViolation | None = None
    refusal: ControlRefusal | None = None


@dataclass(frozen=True)
class _Effects:
    """What a handler adds to a transition (messages without ``ack``)."""

    messages: tuple[Message, ...] = ()
    records: tuple[Record, ...] = ()
    notices: tuple[Message, ...] = ()

    def __add__(self, other: _Effects) -> _Effects:
        return _Effects(
            self.messages + other.messages,
            self.records + other.records,
            self.notices + other.notices,
        )


# -- starting and resuming -------------------------------------------------------------------


def initial_state() -> SessionState:
    """Before :func:`start`: nothing entered yet."""
    return SessionState(phase=Phase.DEMOGRAPHICS, item=-1)


def resumed_state(
    ctx: SessionContext,
    done: Callable[[object], bool],
    attempts: Callable[[PlannedTrial], int],
    *,
    consent_confirmed: bool,
) -> SessionState:
    """The state before :func:`start` for a resumed participant.

    ``done(item)`` says whether a plan item is recorded as finished;
    ``attempts(trial)`` gives the attempt number a trial gets when presented
    next; ``consent_confirmed`` whether the recording holds the confirmation.
    The session continues at the first item not done.
    """
    item = next((i for i, it in enumerate(ctx.plan.items) if not done(it)), len(ctx.plan.items))
    next_attempts = {t.trial_id: attempts(t) for t in ctx.plan.trials}
    return SessionState(
        phase=Phase.DEMOGRAPHICS,
        item=item - 1,
        next_attempts=next_attempts,
        consent_confirmed=consent_confirmed,
    )


def start(ctx: SessionContext, state: SessionState, t: float) -> Transition:
    """Enter the item after ``state.item`` (the first one for a new session).

    Without a confirmed consent (and ``ctx.require_consent``) nothing is entered
    yet: the session waits in phase ``consent`` (the headset is shown ``paused``
    with :data:`CONSENT_PENDING`) until the ``consent`` control.
    """
    if ctx.require_consent and not state.consent_confirmed and state.item + 1 < len(ctx.plan.items):
        waiting = replace(state, phase=Phase.CONSENT)
        where = describe(ctx, waiting)
        return _finish(
            waiting,
            _Effects(
                phase_messages(ctx, waiting),
                (EventRecord("server", "phase", where, t=t),),
                (outline(ctx), {"kind": "phase", **where}),
            ),
        )
    new_state, effects = _enter(ctx, state, state.item + 1, t)
    return _finish(new_state, _Effects(notices=(outline(ctx),)) + effects)


def outline(ctx: SessionContext) -> Message:
    """The participant's plan at a glance (a console notice): blocks, scenario sets, items."""
    questionnaire = ctx.protocol.questionnaire
    return {
        "kind": "session",
        "study": ctx.plan.study,
        "title": ctx.protocol.title,
        "session_id": ctx.session_id,
        **ctx.plan.outline(),
        "trials_per_block": ctx.protocol.design.trials_per_block,
        "questionnaire_items": list(questionnaire.item_ids),
        "reverse_coded": list(questionnaire.reverse_coded),
    }


# -- the transition function -----------------------------------------------------------------


def transition(ctx: SessionContext, state: SessionState, event: SessionEvent) -> Transition:
    """The session's one transition function; see the module docstring."""
    if isinstance(event, Control):
        return _control(ctx, state, event)
    message, t = event.message, event.t
    if isinstance(message, ProtocolViolation):
        if message.seq is not None and message.seq == state.last_seq + 1:
            state = replace(state, last_seq=message.seq)
            state.fingerprints[message.seq] = b""
        return _reject(state, message, t)
    if isinstance(message, Ready):
        return _finish(state, _Effects(phase_messages(ctx, state)))
    if isinstance(message, Heartbeat):
        ack = {"type": "heartbeat_ack", "t": message.t, "server_t": t}
        notice: dict[str, Any] = {"kind": "heartbeat"}
        if message.rtt_ms is not None:
            notice["latency_ms"] = message.rtt_ms
        return _finish(state, _Effects((ack,), notices=(notice,)))
    if isinstance(message, Hello):
        return _reject(
            state,
            ProtocolViolation(
                ErrorCode.ALREADY_CONNECTED,
                "hello on a connection that has completed its handshake; open a new connection",
                message_type="hello",
            ),
            t,
        )
    seq = message.seq
    name = message_type(message)
    if seq <= state.last_seq:
        recorded = state.fingerprints.get(seq)
        if recorded is None or recorded == fingerprint(message):
            return _duplicate(state, message)
        return _reject(
            state,
            ProtocolViolation(
                ErrorCode.SEQ_CONFLICT,
                f"{name} has seq {seq}, but the server processed another event under seq {seq}; "
                f"this one is not applied: the next seq is {state.last_seq + 1} (after any "
                "welcome the next seq is welcome.ack + 1)",
                seq,
                name,
            ),
            t,
        )
    if seq > state.last_seq + 1:
        return _reject(
            state,
            ProtocolViolation(
                ErrorCode.OUT_OF_ORDER,
                f"{name} has seq {seq} but the next expected seq is {state.last_seq + 1}; "
                f"resend from {state.last_seq + 1}",
                seq,
                name,
            ),
            t,
        )
    state = replace(state, last_seq=seq)
    state.fingerprints[seq] = fingerprint(message)
    handler = _HANDLERS.get((state.phase, type(message)))
    if handler is None:
        return _reject(state, _wrong_state(ctx, state, name, seq), t)
    result = handler(ctx, state, message, t)
    if isinstance(result, ProtocolViolation):
        return _reject(state, replace(result, seq=seq, message_type=name), t)
    new_state, effects = result
    if not isinstance(message, StateReport):
        log = EventRecord(
            "headset",
            name,
            {"seq": seq, "phase": state.phase.value},
            t=t,
            key=f"{ctx.session_id}:{seq}",
        )
        effects = _Effects(records=(log,)) + effects
    return _finish(new_state, effects)


def fingerprint(message: ClientEvent) -> bytes:
    """A digest of an event's content (its type and every field; answers in any key order).

    Compared only within this server process (``SessionState.fingerprints``).
    """
    digest = hashlib.blake2b(type(message).__name__.encode(), digest_size=16)
    for f in fields(message):
        value = getattr(message, f.name)
        if isinstance(value, np.ndarray):
            digest.update(value.tobytes())
        elif isinstance(value, Mapping):
            digest.update(repr(sorted(value.items())).encode())
        elif isinstance(value, tuple) and len(value) > 16:
            # a state's 360 hit ids: Python's hash (stable within this process, where the
            # fingerprints live) costs a tenth of their repr
            digest.update(hash(value).to_bytes(8, "little", signed=True))
        else:
            digest.update(repr(value).encode())
        digest.update(b"\x1f")
    return digest.digest()


def _finish(state: SessionState, effects: _Effects) -> Transition:
    messages = tuple({**m, "ack": state.last_seq} for m in effects.messages)
    return Transition(state, messages, effects.records, effects.notices)


REJECTIONS_LOGGED_PER_CODE = 20
"""Rejected frames of one error code logged one by one; further ones are only counted."""


def _reject(state: SessionState, violation: ProtocolViolation, t: float) -> Transition:
    """The ``error`` answer; the event log gets the first rejections of each code one by one,
    then only counts (a ``rejected_counts`` event at the next plan item and at the end), so a
    flood of bad frames cannot flood the participant's event table."""
    code = violation.code.value
    count = state.rejected.get(code, 0) + 1
    state = replace(state, rejected={**state.rejected, code: count})
    error = {
        "type": "error",
        "ack": state.last_seq,
        "code": violation.code.value,
        "reason": violation.reason,
        "state": state.phase.value,
        "reply_to": violation.seq,
    }
    payload = {
        "code": violation.code.value,
        "reason": violation.reason,
        "state": state.phase.value,
        "seq": violation.seq,
        "message_type": violation.message_type,
    }
    if count > REJECTIONS_LOGGED_PER_CODE:
        return Transition(state, (error,), violation=violation)
    notices: tuple[Message, ...] = ({"kind": "rejected", **payload},)
    if count == REJECTIONS_LOGGED_PER_CODE:
        notices += (
            {
                "kind": "log",
                "level": "warning",
                "message": f"{count} frames rejected with {code}: further ones are counted, "
                "not logged one by one (rejected_counts in the event log)",
            },
        )
    return Transition(
        state,
        (error,),
        (EventRecord("server", "rejected", payload, t=t),),
        notices,
        violation=violation,
    )


def _report_rejections(state: SessionState, t: float) -> tuple[SessionState, tuple[Record, ...]]:
    """A ``rejected_counts`` event when rejections went unlogged since the last one."""
    unlogged = any(n > REJECTIONS_LOGGED_PER_CODE for n in state.rejected.values())
    if not unlogged or state.rejected == state.rejected_reported:
        return state, ()
    since = {
        code: n - state.rejected_reported.get(code, 0)
        for code, n in sorted(state.rejected.items())
        if n != state.rejected_reported.get(code, 0)
    }
    payload = {
        "totals": dict(sorted(state.rejected.items())),
        "since_last_report": since,
        "logged_per_code": REJECTIONS_LOGGED_PER_CODE,
    }
    record = EventRecord("server", "rejected_counts", payload, t=t)
    return replace(state, rejected_reported=dict(state.rejected)), (record,)


def _duplicate(state: SessionState, message: ClientMessage) -> Transition:
    ack: Message = {"type": "ack", "ack": state.last_seq, "duplicate": message.seq}  # type: ignore[union-attr]
    resend: tuple[Message, ...] = ()
    if (
        isinstance(message, StateReport)
        and state.trial is not None
        and state.trial.last_reply is not None
        and state.trial.last_reply[0] == message.seq
    ):
        resend = tuple({**m, "ack": state.last_seq} for m in state.trial.last_reply[1])
    return Transition(state, (ack, *resend))


def _wrong_state(
    ctx: SessionContext, state: SessionState, name: str, seq: int
) -> ProtocolViolation:
    return ProtocolViolation(
        ErrorCode.WRONG_STATE,
        f"{name} is not expected in phase '{state.phase.value}'; "
        f"the session expects {EXPECTED[state.phase]}",
        seq,
        name,
    )


# -- entering plan items and the phase commands ----------------------------------------------


def _enter(
    ctx: SessionContext, state: SessionState, item: int, t: float
) -> tuple[SessionState, _Effects]:
    """Move to plan item ``item`` (``len(items)``: the session is done), first recording
    the counts of rejected frames not logged one by one."""
    state, counts = _report_rejections(state, t)
    new_state, effects = _enter_item(ctx, state, item, t)
    return new_state, _Effects(records=counts) + effects


def _enter_item(
    ctx: SessionContext, state: SessionState, item: int, t: float
) -> tuple[SessionState, _Effects]:
    items = ctx.plan.items
    if item >= len(items):
        new_state = replace(state, phase=Phase.DONE, item=len(items), trial=None, paused_from=None)
        effects = _Effects(
            phase_messages(ctx, new_state),
            (EventRecord("server", "phase", {"phase": "done"}, t=t), FinishSession("completed")),
            ({"kind": "phase", "phase": "done"},),
        )
        return new_state, effects
    planned = items[item]
    records: tuple[Record, ...] = ()
    trial: TrialProgress | None = None
    if isinstance(planned, PlannedTrial):
        phase = Phase.TRIAL_READY
        attempt = state.next_attempts.get(planned.trial_id, 1)
        trial = TrialProgress(attempt=attempt, t_shown=t, pose=planned.scenario.scene.start)
        records = (BeginTrial(_trial_keys(planned, attempt), t),)
    elif isinstance(planned, PlannedQuestionnaire):
        phase = Phase.QUESTIONNAIRE
    else:
        phase = {
            "demographics": Phase.DEMOGRAPHICS,
            "instructions": Phase.INSTRUCTIONS,
            "freeform": Phase.FREEFORM,
        }[planned.form]
    new_state = replace(
        state, phase=phase, item=item, trial=trial, paused_from=None, pause_reason=None
    )
    where = describe(ctx, new_state)
    event = EventRecord("server", "phase", where, t=t)
    messages = phase_messages(ctx, new_state)
    # The console draws the scenario the headset is shown (study.console).
    shown = tuple({"kind": "trial", **_without_type(m)} for m in messages if m["type"] == "trial")
    return new_state, _Effects(messages, (*records, event), ({"kind": "phase", **where}, *shown))


def _without_type(message: Message) -> Message:
    return {k: v for k, v in message.items() if k != "type"}


def describe(ctx: SessionContext, state: SessionState) -> dict[str, Any]:
    """Where the session is: phase, item and the trial or block (for logs and the console)."""
    where: dict[str, Any] = {"phase": state.phase.value, "item": state.item}
    planned = _planned(ctx, state)
    if isinstance(planned, PlannedTrial) and state.trial is not None:
        where.update(
            trial_id=planned.trial_id,
            attempt=state.trial.attempt,
            block=planned.block,
            condition=planned.condition.name,
            scenario_id=planned.scenario.id,
        )
    elif isinstance(planned, PlannedQuestionnaire):
        where.update(block=planned.block, condition=planned.condition.name)
    return where


def _planned(
    ctx: SessionContext, state: SessionState
) -> FormItem | PlannedTrial | PlannedQuestionnaire | None:
    if 0 <= state.item < len(ctx.plan.items):
        return ctx.plan.items[state.item]
    return None


def _current_trial(ctx: SessionContext, state: SessionState) -> tuple[PlannedTrial, TrialProgress]:
    planned = _planned(ctx, state)
    assert isinstance(planned, PlannedTrial) and state.trial is not None, state
    return planned, state.trial


def phase_messages(ctx: SessionContext, state: SessionState) -> tuple[Message, ...]:
    """The command(s) that put a (re)connected headset into the current phase (no ``ack``)."""
    protocol = ctx.protocol
    phase = state.phase
    if phase is Phase.PAUSED:
        return ({"type": "paused", "reason": state.pause_reason, "reason_code": state.pause_code},)
    if phase is Phase.CONSENT:
        return ({"type": "paused", "reason": CONSENT_PENDING, "reason_code": "consent"},)
    if phase is Phase.DONE:
        return ({"type": "done"},)
    if phase is Phase.ABORTED:
        return ({"type": "aborted", "reason": state.abort_reason or "aborted"},)
    if phase is Phase.DEMOGRAPHICS:
        fields = []
        for f in protocol.demographics:
            entry: Message = {"id": f.id, "label": f.label, "type": f.type}
            if f.type == "integer":
                entry.update(min=f.min, max=f.max)
            if f.type == "choice":
                entry["choices"] = list(f.choices or ())
            fields.append(entry)
        return ({"type": "demographics_form", "fields": fields},)
    if phase is Phase.INSTRUCTIONS:
        return (
            {
                "type": "instructions",
                "training_trials": len([t for t in ctx.plan.trials if t.phase == "training"]),
            },
        )
    if phase is Phase.QUESTIONNAIRE:
        planned = _planned(ctx, state)
        assert isinstance(planned, PlannedQuestionnaire)
        q = protocol.questionnaire
        return (
            {
                "type": "questionnaire_form",
                "block": planned.block,
                "condition": planned.condition.name,
                "scale": {
                    "min": q.scale.min,
                    "max": q.scale.max,
                    "labels": [{"value": s.value, "text": s.text} for s in q.scale.labels],
                },
                "items": [{"id": i.id, "text": i.text} for i in q.items],
            },
        )
    if phase is Phase.FREEFORM:
        return (
            {
                "type": "freeform_form",
                "questions": [{"id": f.id, "text": f.text} for f in protocol.freeform],
            },
        )
    planned_trial, progress = _current_trial(ctx, state)
    messages: list[Message] = [_trial_message(ctx, planned_trial, progress.attempt)]
    ids = {"trial_id": planned_trial.trial_id, "attempt": progress.attempt}
    if phase is Phase.DRIVING:
        messages.append(
            {
                "type": "drive",
                **ids,
                "next_step": progress.next_step,
                "pose": _pose_dict(progress.pose),
            }
        )
    elif phase is Phase.RANKING:
        messages.append(_halt_message(ctx, planned_trial, progress.attempt, progress.pose))
    return tuple(messages)


def _trial_message(ctx: SessionContext, planned: PlannedTrial, attempt: int) -> Message:
    scenario = planned.scenario
    scene = scenario.scene.to_dict()
    timing = ctx.protocol.timing
    return {
        "type": "trial",
        "trial_id": planned.trial_id,
        "attempt": attempt,
        "phase": planned.phase,
        "block": planned.block,
        "trial_in_block": planned.trial_in_block,
        "trial_index": planned.trial_index,
        "condition": planned.condition.name,
        "visualisation": {"xai": planned.condition.xai, "lidar": planned.condition.lidar},
        "drive_steps": ctx.drive_steps,
        "policy_hz": timing.policy_hz,
        "hold_s": timing.hold_s,
        "scenario": {
            "id": scenario.id,
            "observer": _pose_dict(scenario.observer),
            "start": scene["start"],
            "goal": scene["goal"],
            "obstacles": scene["obstacles"],
        },
    }


def _halt_message(ctx: SessionContext, planned: PlannedTrial, attempt: int, pose: Pose) -> Message:
    return {
        "type": "halt",
        "trial_id": planned.trial_id,
        "attempt": attempt,
        "hold_s": ctx.protocol.timing.hold_s,
        "pose": _pose_dict(pose),
        "object_ids": list(planned.object_ids),
    }


def _pose_dict(pose: Pose) -> dict[str, float]:
    return {"x": pose.x, "y": pose.y, "yaw": pose.yaw}


def _trial_keys(planned: PlannedTrial, attempt: int) -> dict[str, Any]:
    return {
        "phase": planned.phase,
        "block": planned.block,
        "trial_in_block": planned.trial_in_block,
        "trial_index": planned.trial_index,
        "attempt": attempt,
        "condition": planned.condition.name,
        "xai": planned.condition.xai,
        "lidar": planned.condition.lidar,
        "scenario_id": planned.scenario.id,
        "scenario_set": planned.scenario.set_index if planned.phase == "study" else None,
        "object_ids": list(planned.object_ids),
    }


# -- handlers: (phase, message type) -> new state and effects, or a violation ----------------

HandlerResult = tuple[SessionState, _Effects] | ProtocolViolation


def _on_demographics(
    ctx: SessionContext, state: SessionState, message: DemographicsAnswers, t: float
) -> HandlerResult:
    answers = message.answers
    problem = demographics_problem(answers, ctx.protocol.demographics)
    if problem is not None:
        return ProtocolViolation(ErrorCode.INVALID_ANSWER, problem)
    new_state, effects = _enter(ctx, state, state.item + 1, t)
    record = _Effects(
        records=(DemographicsRecord(dict(answers)),),
        notices=({"kind": "form", "form": "demographics"},),
    )
    return new_state, record + effects


def _on_instructions_done(
    ctx: SessionContext, state: SessionState, message: InstructionsDone, t: float
) -> HandlerResult:
    return _enter(ctx, state, state.item + 1, t)


def _check_trial(
    state_trial: tuple[PlannedTrial, TrialProgress], trial_id: str, attempt: int
) -> ProtocolViolation | None:
    planned, progress = state_trial
    if trial_id != planned.trial_id or attempt != progress.attempt:
        return ProtocolViolation(
            ErrorCode.WRONG_TRIAL,
            f"event for trial {trial_id} attempt {attempt}, but the current trial is "
            f"{planned.trial_id} attempt {progress.attempt}",
        )
    return None


def _on_a_press(
    ctx: SessionContext, state: SessionState, message: APress, t: float
) -> HandlerResult:
    current = _current_trial(ctx, state)
    wrong = _check_trial(current, message.trial_id, message.attempt)
    if wrong:
        return wrong
    planned, progress = current
    progress = replace(progress, t_start=t)
    new_state = replace(state, phase=Phase.DRIVING, trial=progress)
    drive = {
        "type": "drive",
        "trial_id": planned.trial_id,
        "attempt": progress.attempt,
        "next_step": 0,
        "pose": _pose_dict(progress.pose),
    }
    where = describe(ctx, new_state)
    return new_state, _Effects((drive,), (TrialTime("t_start", t),), ({"kind": "phase", **where},))


def _on_a_press_again(
    ctx: SessionContext, state: SessionState, message: APress, t: float
) -> HandlerResult:
    """A second A press in the same attempt (a double press, or a headset re-entering the
    trial after a reconnect) changes nothing: it is logged and answered with a plain ack."""
    wrong = _check_trial(_current_trial(ctx, state), message.trial_id, message.attempt)
    if wrong:
        return wrong
    return state, _Effects(({"type": "ack"},))


def _on_state(
    ctx: SessionContext, state: SessionState, message: StateReport, t: float
) -> HandlerResult:
    current = _current_trial(ctx, state)
    wrong = _check_trial(current, message.trial_id, message.attempt)
    if wrong:
        return wrong
    planned, progress = current
    if message.step != progress.next_step:
        return ProtocolViolation(
            ErrorCode.WRONG_STEP,
            f"state for step {message.step}, but the next step is {progress.next_step}",
        )
    scene = planned.scenario.scene
    gap = math.hypot(message.goal[0] - scene.goal[0], message.goal[1] - scene.goal[1])
    if gap > GOAL_TOLERANCE_M:
        return ProtocolViolation(
            ErrorCode.GOAL_MISMATCH,
            f"reported goal {message.goal} is {gap:.3f} m from the scenario's goal {scene.goal}; "
            "load the scenario of the current trial",
        )
    index_of: dict[str | None, int] = {None: NO_HIT}
    index_of.update((object_id, i) for i, object_id in enumerate(scene.obstacle_ids))
    codes = list(map(index_of.get, message.hit_ids))
    if None in codes:
        unknown = message.hit_ids[codes.index(None)]
        return ProtocolViolation(
            ErrorCode.UNKNOWN_OBJECT,
            f"hit_ids names {unknown!r}, which is not in scenario {planned.scenario.id} "
            f"(objects {list(scene.obstacle_ids)})",
        )
    hit_index = np.array(codes, dtype=np.int64)
    off_path = pose_problem(progress.pose, message.pose)
    if off_path:
        return ProtocolViolation(ErrorCode.POSE_MISMATCH, f"step {message.step}: {off_path}")
    world = progress.world or World(scene, ctx.settings)
    misread = lidar_problem(world, message.pose, message.distances, hit_index)
    if misread:
        return ProtocolViolation(ErrorCode.LIDAR_MISMATCH, f"step {message.step}: {misread}")
    nav_state = make_state(message.distances, message.pose, scene.goal, ctx.settings)
    explained = ctx.explainer.explain(nav_state, message.distances, hit_index, len(scene.obstacles))
    v, omega = explained.velocity
    importance = explained.importance
    row = {
        "step": message.step,
        "t": t,
        "x": message.pose.x,
        "y": message.pose.y,
        "yaw": message.pose.yaw,
        "state": nav_state.tolist(),
        "action": explained.action.tolist(),
        "v": v,
        "omega": omega,
        "g": explained.g.tolist(),
        "g_star": explained.g_star.tolist(),
        "degenerate": bool(explained.degenerate),
        "importance": importance.tolist(),
    }
    shown = planned.condition.xai
    importance_map = dict(zip(scene.obstacle_ids, row["importance"], strict=True))
    reply: Message = {
        "type": "step",
        "trial_id": planned.trial_id,
        "attempt": progress.attempt,
        "step": message.step,
        "action": row["action"],
        "velocity": {"v": v, "omega": omega},
        "g_star": row["g_star"] if shown else None,
        "importance": importance_map if shown else None,
    }
    next_step = message.step + 1
    notice = {
        "kind": "step",
        "trial_id": planned.trial_id,
        "attempt": progress.attempt,
        "step": message.step,
        "pose": _pose_dict(message.pose),
        "velocity": {"v": v, "omega": omega},
        "g_star": row["g_star"],
        "importance": importance_map,
        "distances": message.distances.tolist(),
        "hit_ids": list(message.hit_ids),
    }
    replies: tuple[Message, ...] = (reply,)
    records: tuple[Record, ...] = ()
    phase, t_drive_end = Phase.DRIVING, None
    if next_step >= ctx.drive_steps:
        phase, t_drive_end = Phase.RANKING, t
        records = (
            EventRecord(
                "server", "halt", {"trial_id": planned.trial_id, "attempt": progress.attempt}, t=t
            ),
            TrialTime("t_drive_end", t),
        )
    # The server's own integration: the next expected pose (errors cannot accumulate).
    next_pose = unicycle_step(progress.pose, v, omega, ctx.settings.dt)
    if phase is Phase.RANKING:
        replies = (reply, _halt_message(ctx, planned, progress.attempt, next_pose))
    # One replace per dataclass: dataclasses.replace is among the costliest calls of this path.
    progress = replace(
        progress,
        next_step=next_step,
        pose=next_pose,
        steps=(*progress.steps, row),
        importance=tuple(row["importance"]),
        t_drive_end=t_drive_end,
        last_reply=(message.seq, replies),
        world=world,
    )
    new_state = replace(state, phase=phase, trial=progress)
    notices: tuple[Message, ...] = (notice,)
    if phase is Phase.RANKING:
        notices += ({"kind": "phase", **describe(ctx, new_state)},)
    return new_state, _Effects(replies, records, notices)


def _on_ranking(
    ctx: SessionContext, state: SessionState, message: RankingAnswer, t: float
) -> HandlerResult:
    current = _current_trial(ctx, state)
    wrong = _check_trial(current, message.trial_id, message.attempt)
    if wrong:
        return wrong
    planned, progress = current
    ids = planned.object_ids
    unknown = [o for o in message.ranking if o not in ids]
    if unknown:
        return ProtocolViolation(
            ErrorCode.UNKNOWN_OBJECT,
            f"the ranking names {unknown}, not in the trial's objects {list(ids)}",
        )
    repeated = sorted({o for o in message.ranking if message.ranking.count(o) > 1})
    missing = [o for o in ids if o not in message.ranking]
    if repeated or missing:
        return ProtocolViolation(
            ErrorCode.INVALID_RANKING,
            f"the ranking repeats {repeated} and misses {missing}; rank each of {list(ids)} once",
        )
    assert progress.importance is not None and progress.t_drive_end is not None
    hold = ctx.protocol.timing.hold_s / ctx.clock_speed
    t_hold_end = progress.t_drive_end + hold
    if t < t_hold_end:
        return ProtocolViolation(
            ErrorCode.TOO_EARLY,
            f"the ranking arrived {t - progress.t_drive_end:.3f} s after the halt, but the hold "
            f"lasts {hold:.3f} s (hold_s / clock_speed); open the ranking only after the hold "
            "and send it again with the next seq",
        )
    ranks = ranks_of(message.ranking, ids)
    tau = ranking_tau(ranks, progress.importance)
    outcome = {
        "status": "completed",
        "revisions": message.revisions,
        "ranking": list(message.ranking),
        "importance": list(progress.importance),
        "tau": tau,
        "t_shown": progress.t_shown,
        "t_start": progress.t_start,
        "t_drive_end": progress.t_drive_end,
        "t_hold_end": t_hold_end,
        "t_confirmed": t,
        "response_time_s": t - t_hold_end,
    }
    detail = {
        "trial_id": planned.trial_id,
        "attempt": progress.attempt,
        "ranking": list(message.ranking),
        "revisions": message.revisions,
        "headset_response_time_s": message.response_time_s,
        "tau": None if math.isnan(tau) else tau,
    }
    notice = {
        "kind": "ranking",
        **detail,
        "importance": dict(zip(ids, progress.importance, strict=True)),
        "ground_truth": [
            ids[i] for i in np.argsort(-np.asarray(progress.importance), kind="stable")
        ],
    }
    ended = _Effects(
        records=(EndTrial(outcome, progress.steps), EventRecord("server", "ranking", detail, t=t)),
        notices=(notice,),
    )
    new_state, effects = _enter(ctx, state, state.item + 1, t)
    return new_state, ended + effects


def _on_questionnaire(
    ctx: SessionContext, state: SessionState, message: QuestionnaireAnswers, t: float
) -> HandlerResult:
    planned = _planned(ctx, state)
    assert isinstance(planned, PlannedQuestionnaire)
    if message.block != planned.block:
        return ProtocolViolation(
            ErrorCode.WRONG_TRIAL,
            f"questionnaire for block {message.block}, but the current block is {planned.block}",
        )
    problem = questionnaire_problem(message.answers, ctx.protocol.questionnaire)
    if problem is not None:
        return ProtocolViolation(ErrorCode.INVALID_ANSWER, problem)
    block = {
        "block": planned.block,
        "condition": planned.condition.name,
        "xai": planned.condition.xai,
        "lidar": planned.condition.lidar,
    }
    recorded = _Effects(
        records=(QuestionnaireRecord(block, dict(message.answers), t),),
        notices=(
            {"kind": "questionnaire", "block": planned.block, "answers": dict(message.answers)},
        ),
    )
    new_state, effects = _enter(ctx, state, state.item + 1, t)
    return new_state, recorded + effects


def _on_freeform(
    ctx: SessionContext, state: SessionState, message: FreeformAnswers, t: float
) -> HandlerResult:
    problem = freeform_problem(message.answers, ctx.protocol.freeform)
    if problem is not None:
        return ProtocolViolation(ErrorCode.INVALID_ANSWER, problem)
    recorded = _Effects(
        records=(FreeformRecord(dict(message.answers), t),),
        notices=({"kind": "form", "form": "freeform"},),
    )
    new_state, effects = _enter(ctx, state, state.item + 1, t)
    return new_state, recorded + effects


_HANDLERS: Mapping[tuple[Phase, type], Callable[..., HandlerResult]] = {
    (Phase.DEMOGRAPHICS, DemographicsAnswers): _on_demographics,
    (Phase.INSTRUCTIONS, InstructionsDone): _on_instructions_done,
    (Phase.TRIAL_READY, APress): _on_a_press,
    (Phase.DRIVING, APress): _on_a_press_again,
    (Phase.RANKING, APress): _on_a_press_again,
    (Phase.DRIVING, StateReport): _on_state,
    (Phase.RANKING, RankingAnswer): _on_ranking,
    (Phase.QUESTIONNAIRE, QuestionnaireAnswers): _on_questionnaire,
    (Phase.FREEFORM, FreeformAnswers): _on_freeform,
}


# -- experimenter control --------------------------------------------------------------------


def _control(ctx: SessionContext, state: SessionState, control: Control) -> Transition:
    action = control.action
    effective = state.paused_from if state.phase is Phase.PAUSED else state.phase

    def refuse(code: str, reason: str) -> Transition:
        payload = {
            "action": action.value,
            "code": code,
            "reason": reason,
            "state": state.phase.value,
        }
        return Transition(
            state,
            (),
            (EventRecord("console", "control_refused", payload, t=control.t),),
            ({"kind": "control", "ok": False, **payload},),
            refusal=ControlRefusal(code, reason),
        )

    if action in NEEDS_REASON and not (control.reason or "").strip():
        return refuse("reason_required", f"{action.value} needs a reason; say why, it is recorded")
    if action is ControlAction.NOTE and not (control.note or "").strip():
        return refuse("note_required", "a note needs its text")
    if state.phase in (Phase.DONE, Phase.ABORTED) and action is not ControlAction.NOTE:
        return refuse(
            "wrong_state",
            f"cannot {action.value} in phase '{state.phase.value}': the session has ended",
        )
    if action is ControlAction.RESUME and state.phase is not Phase.PAUSED:
        return refuse(
            "wrong_state",
            f"cannot resume in phase '{state.phase.value}': the session is not paused",
        )
    if action is ControlAction.PAUSE and state.phase is Phase.CONSENT:
        return refuse(
            "wrong_state",
            "cannot pause in phase 'consent': the session waits for consent and has not begun",
        )
    if action is ControlAction.CONSENT and state.consent_confirmed:
        return refuse("wrong_state", "consent is already confirmed for this session")
    if action is ControlAction.PAUSE and state.phase is Phase.PAUSED:
        return refuse(
            "wrong_state", "cannot pause in phase 'paused': the session is already paused"
        )
    if action in (ControlAction.REPEAT, ControlAction.SKIP) and effective not in TRIAL_PHASES:
        return refuse(
            "wrong_state",
            f"cannot {action.value} in phase '{state.phase.value}': "
            "only a trial can be repeated or skipped",
        )
    payload = {
        "action": action.value,
        "reason": control.reason,
        "note": control.note,
        **describe(ctx, state),
    }
    log = _Effects(
        records=(EventRecord("console", "control", payload, t=control.t),),
        notices=({"kind": "control", "ok": True, **payload},),
    )
    t = control.t
    if action is ControlAction.NOTE:
        return _finish(state, log)
    if action is ControlAction.CONSENT:
        confirmed = replace(state, consent_confirmed=True)
        if state.phase is not Phase.CONSENT:
            return _finish(confirmed, log)
        new_state, effects = _enter(ctx, confirmed, state.item + 1, t)
        return _finish(new_state, log + effects)
    if action is ControlAction.PAUSE:
        new_state = replace(
            state,
            phase=Phase.PAUSED,
            paused_from=state.phase,
            pause_reason=control.reason,
            pause_code=control.reason_code,
        )
        return _finish(
            new_state,
            log
            + _Effects(
                phase_messages(ctx, new_state), (), ({"kind": "phase", **describe(ctx, new_state)},)
            ),
        )
    if action is ControlAction.RESUME:
        assert state.paused_from is not None
        new_state = replace(state, phase=state.paused_from, paused_from=None, pause_reason=None)
        return _finish(
            new_state,
            log
            + _Effects(
                phase_messages(ctx, new_state), (), ({"kind": "phase", **describe(ctx, new_state)},)
            ),
        )
    ended = _end_attempt(
        ctx,
        state,
        {
            ControlAction.REPEAT: "repeated",
            ControlAction.SKIP: "skipped",
            ControlAction.ABORT: "aborted",
        }[action],
    )
    if action is ControlAction.ABORT:
        state, counts = _report_rejections(state, t)
        ended = _Effects(records=counts) + ended
        new_state = replace(
            state, phase=Phase.ABORTED, trial=None, paused_from=None, abort_reason=control.reason
        )
        effects = _Effects(
            phase_messages(ctx, new_state),
            (EventRecord("server", "phase", {"phase": "aborted"}, t=t), FinishSession("aborted")),
            ({"kind": "phase", "phase": "aborted"},),
        )
        return _finish(new_state, log + ended + effects)
    if action is ControlAction.REPEAT:
        planned, progress = _current_trial(ctx, state)
        attempts = {**state.next_attempts, planned.trial_id: progress.attempt + 1}
        new_state, effects = _enter(ctx, replace(state, next_attempts=attempts), state.item, t)
        return _finish(new_state, log + ended + effects)
    new_state, effects = _enter(ctx, state, state.item + 1, t)
    return _finish(new_state, log + ended + effects)


def _end_attempt(ctx: SessionContext, state: SessionState, status: str) -> _Effects:
    """Record the attempt in progress (if any) with ``status`` and whatever it reached."""
    effective = state.paused_from if state.phase is Phase.PAUSED else state.phase
    if effective not in TRIAL_PHASES:
        return _Effects()
    _, progress = _current_trial(ctx, state)
    outcome = {
        "status": status,
        "revisions": 0,
        "importance": list(progress.importance)
        if progress.t_drive_end is not None and progress.importance
        else None,
        "t_shown": progress.t_shown,
        "t_start": progress.t_start,
        "t_drive_end": progress.t_drive_end,
    }
    return _Effects(records=(EndTrial(outcome, progress.steps),))


class Session:
    """A session's context and current state, advanced by :func:`transition` (still no I/O)."""

    def __init__(self, ctx: SessionContext, state: SessionState | None = None) -> None:
        self.ctx = ctx
        self.state = state or initial_state()

    def start(self, t: float) -> Transition:
        result = start(self.ctx, self.state, t)
        self.state = result.state
        return result

    def handle(self, event: SessionEvent) -> Transition:
        result = transition(self.ctx, self.state, event)
        self.state = result.state
        return result

    def receive(self, message: ClientMessage | ProtocolViolation, t: float) -> Transition:
        return self.handle(Received(message, t))

    def control(
        self,
        action: ControlAction | str,
        t: float,
        *,
        reason: str | None = None,
        note: str | None = None,
        reason_code: str = "experimenter",
    ) -> Transition:
        return self.handle(Control(ControlAction(action), t, reason, note, reason_code))
