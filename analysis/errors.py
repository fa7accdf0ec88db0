"""Errors of the analysis; each says what is wrong and what to do.

- :class:`AnalysisError`: base class.
- :class:`DataError`: recorded data cannot be analysed as it is (missing
  folders, malformed tables, inconsistent values); the message names the file,
  column or participant.
- :class:`PolicyError`: an exclusion-policy file or option is malformed.
"""

from __future__ import annotations

from study.errors import StudyError


class AnalysisError(StudyError):
    """The analysis cannot proceed as asked."""


class DataError(AnalysisError):
    """Recorded data is missing, malformed or inconsistent; the message says where."""


class PolicyError(AnalysisError):
    """An exclusion policy is malformed or asks for something impossible."""
