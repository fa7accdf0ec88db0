"""The experimenter's actions from the console: pause, resume, repeat, skip, abort, note, consent.

:func:`control_transition` checks an action against the state (a refusal names
the state) and applies it. Pure.
"""

from __future__ import annotations

from dataclasses import replace

from study.sansio.controls import NEEDS_REASON, ControlAction
from study.sansio.records import (
    EventRecord,
    FinishSession,
)
from study.sansio.session.attempts import end_attempt
from study.sansio.session.core import enter, finish, report_rejections
from study.sansio.session.messages import current_trial, describe, phase_event, phase_messages
from study.sansio.session.presence import hold_for_absence
from study.sansio.session.state import (
    TRIAL_PHASES,
    Control,
    ControlRefusal,
    Effects,
    Phase,
    SessionContext,
    SessionState,
    Transition,
)


def control_transition(ctx: SessionContext, state: SessionState, control: Control) -> Transition:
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
    if action is ControlAction.PAUSE and state.phase is Phase.PAUSED and state.pause_code != "away":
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
    log = Effects(
        records=(EventRecord("console", "control", payload, t=control.t),),
        notices=({"kind": "control", "ok": True, **payload},),
    )
    t = control.t
    if action is ControlAction.NOTE:
        return finish(state, log)
    if action is ControlAction.CONSENT:
        confirmed = replace(state, consent_confirmed=True)
        if state.phase is not Phase.CONSENT:
            return finish(confirmed, log)
        new_state, effects = enter(ctx, confirmed, state.item + 1, t)
        return finish(new_state, log + effects)
    if action is ControlAction.PAUSE:
        new_state = replace(
            state,
            phase=Phase.PAUSED,
            paused_from=effective,
            pause_reason=control.reason,
            pause_code=control.reason_code,
        )
        return finish(
            new_state,
            log
            + Effects(
                phase_messages(ctx, new_state),
                (),
                ({"kind": "phase", **phase_event(ctx, new_state)},),
            ),
        )
    if action is ControlAction.RESUME:
        assert state.paused_from is not None
        # Resuming a session held for the participant's absence runs it on while they are
        # away (a headset whose presence sensing fails); what they saw is still recorded.
        new_state = replace(
            state,
            phase=state.paused_from,
            paused_from=None,
            pause_reason=None,
            presence_override=state.presence_override or state.pause_code == "away",
        )
        new_state, held = hold_for_absence(ctx, new_state, t)
        if held.messages:
            return finish(new_state, log + held)
        return finish(
            new_state,
            log
            + held
            + Effects(
                phase_messages(ctx, new_state), (), ({"kind": "phase", **describe(ctx, new_state)},)
            ),
        )
    ended = end_attempt(
        ctx,
        state,
        {
            ControlAction.REPEAT: "repeated",
            ControlAction.SKIP: "skipped",
            ControlAction.ABORT: "aborted",
        }[action],
        t,
    )
    if action is ControlAction.ABORT:
        state, counts = report_rejections(state, t)
        ended = Effects(records=counts) + ended
        new_state = replace(
            state, phase=Phase.ABORTED, trial=None, paused_from=None, abort_reason=control.reason
        )
        effects = Effects(
            phase_messages(ctx, new_state),
            (EventRecord("server", "phase", {"phase": "aborted"}, t=t), FinishSession("aborted")),
            ({"kind": "phase", "phase": "aborted"},),
        )
        return finish(new_state, log + ended + effects)
    if action is ControlAction.REPEAT:
        planned, progress = current_trial(ctx, state)
        attempts = {**state.next_attempts, planned.trial_id: progress.attempt + 1}
        new_state, effects = enter(ctx, replace(state, next_attempts=attempts), state.item, t)
        return finish(new_state, log + ended + effects)
    new_state, effects = enter(ctx, state, state.item + 1, t)
    return finish(new_state, log + ended + effects)
