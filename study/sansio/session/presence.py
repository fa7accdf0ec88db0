"""The participant's presence (protocol 1.5.0): a drive or hold is seen whole, or seen again.

A headset that reports presence (``presence``, and ``ready`` after every
welcome) tells the server whether the participant is in VR with the page
visible. :func:`on_presence` records each change and applies the rule: while
the participant is away a trial waits (``paused``, code ``away``); a drive or
a hold they left is recorded as ``repeated`` with what they saw of it and is
presented again as the next attempt, which starts when they are back. Away
during a ranking after the hold, a questionnaire or a form changes nothing (the
screen waits). A headset that reports nothing counts as present. Pure.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from study.sansio.codec import Presence
from study.sansio.records import EventRecord
from study.sansio.session.attempts import end_attempt, hold_end, seen_fractions
from study.sansio.session.core import away_pause, enter
from study.sansio.session.messages import (
    current_trial,
    describe,
    phase_event,
    phase_messages,
    shown_scenarios,
)
from study.sansio.session.state import (
    Effects,
    Phase,
    SessionContext,
    SessionState,
)


def on_presence(
    ctx: SessionContext, state: SessionState, presence: Presence | None, t: float
) -> tuple[SessionState, Effects]:
    """Take a presence report (None: a headset that reports none) and apply the rule.

    The effects carry the headset's messages only when the phase changed (held, or
    going on after the participant's return).
    """
    was_present, reported = state.present, state.presence
    state = replace(state, presence=presence)
    effects = Effects()
    if presence != reported:
        payload = {
            "in_vr": None if presence is None else presence.in_vr,
            "visible": None if presence is None else presence.visible,
            "present": state.present,
            "reported": presence is not None,
            **describe(ctx, state),
        }
        effects = Effects(
            records=(EventRecord("headset", "presence", payload, t=t),),
            notices=({"kind": "presence", **payload},),
        )
    if state.present != was_present and state.trial is not None and state.trial.presence:
        progress = replace(state.trial, presence=(*state.trial.presence, (t, state.present)))
        state = replace(state, trial=progress)
    if state.present:
        state = replace(state, presence_override=False)
        if state.phase is Phase.PAUSED and state.pause_code == "away":
            return _go_on(ctx, state, effects)
        return state, effects
    held, holding = hold_for_absence(ctx, state, t)
    return held, effects + holding


def hold_for_absence(
    ctx: SessionContext, state: SessionState, t: float
) -> tuple[SessionState, Effects]:
    """While the participant is away: an unstarted trial waits, a drive or a hold under way
    is recorded ``repeated`` and waits as the next attempt. Elsewhere nothing changes."""
    if not state.waits_for_participant:
        return state, Effects()
    if state.phase is Phase.TRIAL_READY:
        held = away_pause(state)
        return held, _announced(ctx, held)
    if state.phase not in (Phase.DRIVING, Phase.RANKING):
        return state, Effects()
    planned, progress = current_trial(ctx, state)
    end = hold_end(ctx, progress)
    if state.phase is Phase.RANKING and end is not None and t >= end:
        return state, Effects()
    cut = {
        "trial_id": planned.trial_id,
        "attempt": progress.attempt,
        "next_attempt": progress.attempt + 1,
        "during": "drive" if state.phase is Phase.DRIVING else "hold",
        **seen_fractions(ctx, progress, t),
    }
    ended = end_attempt(ctx, state, "repeated", t) + Effects(
        records=(EventRecord("server", "away_repeat", cut, t=t),),
        notices=(away_repeat_notice(cut),),
    )
    attempts = {**state.next_attempts, planned.trial_id: progress.attempt + 1}
    held, entered = enter(ctx, replace(state, next_attempts=attempts), state.item, t)
    return held, ended + entered


def _go_on(
    ctx: SessionContext, state: SessionState, effects: Effects
) -> tuple[SessionState, Effects]:
    """The participant is back: the held trial is shown (again) and waits for the A press."""
    assert state.paused_from is not None
    back = replace(state, phase=state.paused_from, paused_from=None, pause_reason=None)
    return back, effects + _announced(ctx, back)


def _announced(ctx: SessionContext, state: SessionState) -> Effects:
    """The phase's command for the headset; the phase (and the scenario shown) for the console."""
    messages = phase_messages(ctx, state)
    notices = ({"kind": "phase", **phase_event(ctx, state)}, *shown_scenarios(messages))
    return Effects(messages, (), notices)


def away_repeat_notice(cut: Mapping[str, Any]) -> dict[str, Any]:
    """The console's log line of an ``away_repeat`` record (``cut`` is its payload)."""
    message = (
        f"participant out of VR during the {cut['during']} of {cut['trial_id']} attempt "
        f"{cut['attempt']}: it is recorded as repeated and shown again as attempt "
        f"{cut['next_attempt']} when they are back"
    )
    return {
        "kind": "log",
        "level": "warning",
        "code": "away_repeat",
        "trial_id": cut["trial_id"],
        "attempt": cut["attempt"],
        "message": message,
    }
