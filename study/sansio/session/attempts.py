"""How an attempt ends: what the participant saw of it, and its record when cut short.

:func:`seen_fractions` measures the drive (in policy steps) and the hold (in
seconds) the participant was present for; :func:`end_attempt` records the
attempt in progress with a status (repeated, skipped, aborted). Pure.
"""

from __future__ import annotations

from collections.abc import Sequence

from study.sansio.records import EndTrial
from study.sansio.session.messages import current_trial
from study.sansio.session.state import (
    TRIAL_PHASES,
    Effects,
    Phase,
    SessionContext,
    SessionState,
    TrialProgress,
)


def hold_end(ctx: SessionContext, progress: TrialProgress) -> float | None:
    """When the attempt's hold ends (``hold_s / clock_speed`` after the halt), once halted."""
    if progress.t_drive_end is None:
        return None
    return progress.t_drive_end + ctx.protocol.timing.hold_s / ctx.clock_speed


def present_seconds(changes: Sequence[tuple[float, bool]], start: float, end: float) -> float:
    """Seconds of ``[start, end]`` the participant was present, from ``(t, present)`` changes.

    >>> present_seconds([(0.0, True), (2.5, False), (3.0, True)], 2.0, 4.0)
    1.5
    """
    seen = 0.0
    for (t, present), (t_next, _) in zip(changes, [*changes[1:], (end, False)], strict=True):
        if present:
            seen += max(0.0, min(t_next, end) - max(t, start))
    return seen


def seen_fractions(
    ctx: SessionContext, progress: TrialProgress, t: float
) -> dict[str, float | None]:
    """``seen_drive_fraction`` and ``seen_hold_fraction`` of the attempt as of ``t``.

    The drive counts the steps answered while the participant was present over all
    ``drive_steps``; the hold the seconds present over its whole length. Both are None
    when the headset reports no presence (unknown).
    """
    if not progress.presence:
        return {"seen_drive_fraction": None, "seen_hold_fraction": None}
    end = hold_end(ctx, progress)
    hold = 0.0
    if end is not None and progress.t_drive_end is not None:
        length = end - progress.t_drive_end
        seen = present_seconds(progress.presence, progress.t_drive_end, min(t, end))
        hold = min(1.0, seen / length) if length > 0 else 1.0
    return {
        "seen_drive_fraction": progress.steps_seen / ctx.drive_steps,
        "seen_hold_fraction": hold,
    }


def end_attempt(ctx: SessionContext, state: SessionState, status: str, t: float) -> Effects:
    """Record the attempt in progress (if any) with ``status`` and whatever it reached."""
    effective = state.paused_from if state.phase is Phase.PAUSED else state.phase
    if effective not in TRIAL_PHASES:
        return Effects()
    _, progress = current_trial(ctx, state)
    outcome = {
        "status": status,
        "revisions": 0,
        "importance": list(progress.importance)
        if progress.t_drive_end is not None and progress.importance
        else None,
        "t_shown": progress.t_shown,
        "t_start": progress.t_start,
        "t_drive_end": progress.t_drive_end,
        **seen_fractions(ctx, progress, t),
    }
    return Effects(records=(EndTrial(outcome, progress.steps),))
