"""The experimenter's control vocabulary, written once: which actions exist, which need a reason.

The session applies the actions (:mod:`study.sansio.session`), the server adds
:data:`ALLOW_TAKEOVER` (:mod:`study.server.app`), the console checks a request
against them before it calls the hub (:mod:`study.console.messages`), and the
console page receives :func:`control_vocabulary` in its first ``snapshot``
(``controls``), so the page hard-codes none of it. The console's wire format
(``protocols/schemas/console/``) lists the same actions; a test keeps them equal.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any, Final


class ControlAction(StrEnum):
    """Experimenter actions on a running session (from the console)."""

    PAUSE = "pause"
    RESUME = "resume"
    REPEAT = "repeat"
    SKIP = "skip"
    ABORT = "abort"
    NOTE = "note"
    CONSENT = "consent"


ALLOW_TAKEOVER: Final = "allow_takeover"
"""Not a session action: the server lets the device named in the request's ``device_id``
(one refused ``device_busy``) take the session over (headset protocol section 2)."""

CONTROL_ACTIONS: Final[tuple[str, ...]] = (*(a.value for a in ControlAction), ALLOW_TAKEOVER)
"""Every action a console may send in a ``control`` request."""

NEEDS_REASON: Final = frozenset({ControlAction.REPEAT, ControlAction.SKIP, ControlAction.ABORT})
"""Actions refused without a reason: the reason goes into the participant's event log."""

ENDS_ATTEMPT: Final = frozenset({ControlAction.REPEAT, ControlAction.SKIP, ControlAction.ABORT})
"""Actions that, during a trial, end its attempt (recorded as repeated, skipped or aborted)."""

NEEDS_NOTE: Final = frozenset({ControlAction.NOTE})
"""Actions refused without the note's text."""

NEEDS_DEVICE: Final = frozenset({ALLOW_TAKEOVER})
"""Actions refused without ``device_id``: the headset the experimenter picked (one that asked
for the session), so an approval never goes to whoever knocked last."""

SETUP_ACTIONS: Final[tuple[str, ...]] = ("propose", "start", "abort")
"""What a console may ask before a session (``hub.setup``): what starting would do, start,
and abort an interrupted session (with a reason) so its number is free again."""

SETUP_NEEDS_REASON: Final = frozenset({"abort"})
"""Setup actions refused without a reason."""

MAX_TEXT_CHARS: Final = 2000
"""Longest reason or note accepted; a longer one is refused rather than cut."""


def control_vocabulary() -> dict[str, Any]:
    """The vocabulary as JSON, for the console page (its first snapshot's ``controls``)."""
    return {
        "actions": list(CONTROL_ACTIONS),
        "needs_reason": sorted(a.value for a in NEEDS_REASON),
        "needs_note": sorted(a.value for a in NEEDS_NOTE),
        "needs_device": sorted(NEEDS_DEVICE),
        "ends_attempt": sorted(a.value for a in ENDS_ATTEMPT),
        "setup_actions": list(SETUP_ACTIONS),
        "setup_needs_reason": sorted(SETUP_NEEDS_REASON),
        "max_text_chars": MAX_TEXT_CHARS,
    }
