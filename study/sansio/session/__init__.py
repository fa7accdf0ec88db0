"""The session as a state machine (sans-I/O): see :mod:`study.sansio.session.machine`.

Modules: ``state`` (types), ``messages`` (what is sent), ``core`` (acks, errors, plan
items), ``attempts`` (how an attempt ends, what was seen of it), ``headset`` (the
headset's events), ``presence`` (the participant away and back), ``experimenter`` (the
console's actions),
``machine`` (:func:`transition`, :class:`Session`).
"""

from study.sansio.session.core import REJECTIONS_LOGGED_PER_CODE
from study.sansio.session.machine import (
    Session,
    fingerprint,
    initial_state,
    resumed_state,
    start,
    transition,
)
from study.sansio.session.messages import describe, outline, phase_messages
from study.sansio.session.state import (
    CONSENT_PENDING,
    EXPECTED,
    PAUSE_CODES,
    TRIAL_PHASES,
    Control,
    ControlRefusal,
    ExplainerLike,
    Notice,
    Phase,
    Received,
    SessionContext,
    SessionEvent,
    SessionState,
    StepExplanationLike,
    Transition,
    TrialProgress,
)

__all__ = [
    "CONSENT_PENDING",
    "EXPECTED",
    "PAUSE_CODES",
    "REJECTIONS_LOGGED_PER_CODE",
    "TRIAL_PHASES",
    "Control",
    "ControlRefusal",
    "ExplainerLike",
    "Notice",
    "Phase",
    "Received",
    "Session",
    "SessionContext",
    "SessionEvent",
    "SessionState",
    "StepExplanationLike",
    "Transition",
    "TrialProgress",
    "describe",
    "fingerprint",
    "initial_state",
    "outline",
    "phase_messages",
    "resumed_state",
    "start",
    "transition",
]
