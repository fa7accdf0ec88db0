"""Participant labels, their pattern and the accepted spellings agree."""

from __future__ import annotations

import pytest

from study.errors import ParticipantError
from study.participants import PARTICIPANT_ID, parse_participant_number, participant_label
from study.recording.schema import participant_dir


def test_labels_are_p_and_three_digits() -> None:
    assert participant_label(7) == "P007" and participant_label(124) == "P124"
    assert participant_label(1000) == "P1000"


@pytest.mark.parametrize("number", [1, 7, 99, 999, 1000, 12345])
def test_every_label_matches_the_recorded_pattern_and_parses_back(number: int) -> None:
    label = participant_label(number)
    assert PARTICIPANT_ID.match(label)
    assert parse_participant_number(label) == number
    assert participant_dir("root", "study", label).name == label


@pytest.mark.parametrize("spelling", ["P007", "p7", "7", " 007 ", 7])
def test_every_accepted_spelling_is_the_same_participant(spelling: object) -> None:
    assert parse_participant_number(spelling) == 7


@pytest.mark.parametrize("bad", ["P0", "0", "x7", "P-7", "", "7a", 0, -3, True, 2.0, None])
def test_a_malformed_participant_is_refused_with_what_to_type(bad: object) -> None:
    with pytest.raises(ParticipantError, match=r"is not like P007 or 7; use a number from 1"):
        parse_participant_number(bad)
