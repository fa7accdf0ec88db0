"""Participant identity: the number the order ledger counts and the label every record carries.

Participant 7 is ``P007`` in folder names, ``session.json`` and every table
row; the ledger, the console and every command accept ``P007``, ``p7`` or
``7``. The label, its pattern and the parsing live here, below recording,
design, server and sim, so they cannot disagree.

>>> participant_label(7), parse_participant_number("p7"), bool(PARTICIPANT_ID.match("P007"))
('P007', 7, True)
"""

from __future__ import annotations

import re
from typing import Final

from study.errors import ParticipantError

PARTICIPANT_ID: Final = re.compile(r"^P\d{3,}$")
"""Participant labels: ``P`` and at least three digits (``P001``; ``P1000`` past 999)."""


def participant_label(number: int) -> str:
    """``P007`` for participant 7 (the recorded folder name)."""
    return f"P{number:03d}"


def parse_participant_number(text: object) -> int:
    """``P007``, ``p7``, ``7`` (or the int 7) -> 7; :class:`ParticipantError` otherwise.

    The one spelling of a participant for every command and the console.
    """
    if isinstance(text, int) and not isinstance(text, bool):
        text = str(text)
    match = re.fullmatch(r"[Pp]?0*(\d+)", text.strip()) if isinstance(text, str) else None
    if match is None or int(match.group(1)) < 1:
        raise ParticipantError(f"participant {text!r} is not like P007 or 7; use a number from 1")
    return int(match.group(1))
