"""Errors of the experimenter console; each says what is wrong and what to do.

- :class:`ConsoleError`: base class.
- :class:`ControlRequestError`: a control message from a console is malformed or
  lacks a required reason; nothing was applied.
"""

from __future__ import annotations

from study.errors import StudyError


class ConsoleError(StudyError):
    """The experimenter console cannot do what was asked."""


class ControlRequestError(ConsoleError):
    """A control request is malformed or incomplete; the session was not changed."""
