"""The steps every handler ends with: acknowledging, rejecting, entering the next plan item.

:func:`finish` stamps ``ack`` on a transition's messages, :func:`reject` answers
a refused event with ``error`` (and counts rejections past a limit),
:func:`enter` moves to a plan item and says so. Pure.
"""

from __future__ import annotations

from dataclasses import replace

from study.sansio.codec import (
    ClientMessage,
    ErrorCode,
    ProtocolViolation,
    StateReport,
)
from study.sansio.outgoing import Ack, ServerError, ServerMessage
from study.sansio.plan import PlannedQuestionnaire, PlannedTrial
from study.sansio.records import (
    BeginTrial,
    EventRecord,
    FinishSession,
    Record,
)
from study.sansio.session.messages import (
    phase_event,
    phase_messages,
    shown_scenarios,
    trial_keys,
)
from study.sansio.session.state import (
    AWAY_TEXT,
    EXPECTED,
    Effects,
    Notice,
    Phase,
    SessionContext,
    SessionState,
    Transition,
    TrialProgress,
)


def finish(state: SessionState, effects: Effects) -> Transition:
    messages = tuple(m.with_ack(state.last_seq) for m in effects.messages)
    return Transition(state, messages, effects.records, effects.notices)


REJECTIONS_LOGGED_PER_CODE = 20
"""Rejected frames of one error code logged one by one; further ones are only counted."""


def reject(state: SessionState, violation: ProtocolViolation, t: float) -> Transition:
    """The ``error`` answer; the event log gets the first rejections of each code one by one,
    then only counts (a ``rejected_counts`` event at the next plan item and at the end), so a
    flood of bad frames cannot flood the participant's event table."""
    code = violation.code.value
    count = state.rejected.get(code, 0) + 1
    state = replace(state, rejected={**state.rejected, code: count})
    error = ServerError(
        state.last_seq, violation.code, violation.reason, state.phase.value, violation.seq
    )
    payload = {
        "code": violation.code.value,
        "reason": violation.reason,
        "state": state.phase.value,
        "seq": violation.seq,
        "message_type": violation.message_type,
    }
    if count > REJECTIONS_LOGGED_PER_CODE:
        return Transition(state, (error,), violation=violation)
    notices: tuple[Notice, ...] = ({"kind": "rejected", **payload},)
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


def report_rejections(state: SessionState, t: float) -> tuple[SessionState, tuple[Record, ...]]:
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


def duplicate(state: SessionState, message: ClientMessage) -> Transition:
    ack = Ack(duplicate=message.seq, ack=state.last_seq)  # type: ignore[union-attr]
    resend: tuple[ServerMessage, ...] = ()
    if (
        isinstance(message, StateReport)
        and state.trial is not None
        and state.trial.last_reply is not None
        and state.trial.last_reply[0] == message.seq
    ):
        resend = tuple(m.with_ack(state.last_seq) for m in state.trial.last_reply[1])
    return Transition(state, (ack, *resend))


def wrong_state(ctx: SessionContext, state: SessionState, name: str, seq: int) -> ProtocolViolation:
    return ProtocolViolation(
        ErrorCode.WRONG_STATE,
        f"{name} is not expected in phase '{state.phase.value}'; "
        f"the session expects {EXPECTED[state.phase]}",
        seq,
        name,
    )


def enter(
    ctx: SessionContext, state: SessionState, item: int, t: float
) -> tuple[SessionState, Effects]:
    """Move to plan item ``item`` (``len(items)``: the session is done), first recording
    the counts of rejected frames not logged one by one."""
    state, counts = report_rejections(state, t)
    new_state, effects = enter_item(ctx, state, item, t)
    return new_state, Effects(records=counts) + effects


def enter_item(
    ctx: SessionContext, state: SessionState, item: int, t: float
) -> tuple[SessionState, Effects]:
    items = ctx.plan.items
    if item >= len(items):
        new_state = replace(state, phase=Phase.DONE, item=len(items), trial=None, paused_from=None)
        effects = Effects(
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
        trial = TrialProgress(
            attempt=attempt,
            t_shown=t,
            pose=planned.scenario.scene.start,
            presence=() if state.presence is None else ((t, state.present),),
        )
        records = (BeginTrial(trial_keys(planned, attempt), t),)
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
    if trial is not None and state.waits_for_participant:
        new_state = away_pause(new_state)
    where = phase_event(ctx, new_state)
    event = EventRecord("server", "phase", where, t=t)
    messages = phase_messages(ctx, new_state)
    notices = ({"kind": "phase", **where}, *shown_scenarios(messages))
    return new_state, Effects(messages, (*records, event), notices)


def away_pause(state: SessionState) -> SessionState:
    """The trial in ``state`` held until the participant is back (``paused``, code ``away``)."""
    return replace(
        state,
        phase=Phase.PAUSED,
        paused_from=state.phase,
        pause_reason=AWAY_TEXT,
        pause_code="away",
    )
