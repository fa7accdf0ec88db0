"""Errors of the explanation pipeline.

- :class:`AttributionError`: an input to the attribution, mapping or ranking
  functions has the wrong shape, range or kind; the message says what was
  expected.
"""

from __future__ import annotations

from study.errors import StudyError


class AttributionError(StudyError):
    """An attribution input is malformed (shape, range, option); the message says what to pass."""
