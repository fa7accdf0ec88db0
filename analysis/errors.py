"""Errors of the analysis; each says what is wrong and what to do.

- :class:`AnalysisError`: base class.
- :class:`DataError`: recorded data cannot be analysed as it is (missing
  folders, malformed tables, inconsistent values); the message names the file,
  column or participant.
- :class:`ExclusionPolicyError`: an exclusion-policy file or option is malformed (named
  apart from the navigation policy, :mod:`study.policy`).
- :class:`TooFewParticipantsError`: an rmANOVA has fewer than 2 complete
  participants (a pilot); carries ``n`` and the ``incomplete`` report.
"""

from __future__ import annotations

from typing import Any

from study.errors import StudyError


class AnalysisError(StudyError):
    """The analysis cannot proceed as asked."""


class DataError(AnalysisError):
    """Recorded data is missing, malformed or inconsistent; the message says where."""


class ExclusionPolicyError(AnalysisError):
    """An exclusion policy is malformed or asks for something impossible."""


class TooFewParticipantsError(AnalysisError):
    """Fewer than 2 participants with every condition; the message says who lacks what."""

    def __init__(self, message: str, *, n: int, incomplete: Any) -> None:
        super().__init__(message)
        self.n = n
        self.incomplete = incomplete
