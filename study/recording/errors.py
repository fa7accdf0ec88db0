"""Errors of the recorder; each says what is wrong and what to do.

- :class:`RecordingError`: base class.
- :class:`ParticipantExistsError`: the participant's folder already holds a session.
- :class:`NothingToResumeError`: ``resume=True`` for a participant with no recorded session.
- :class:`RecordValidationError`: a record does not match the table's schema.
- :class:`RecordConflictError`: a record's key was already written with different content.
"""

from __future__ import annotations

from pathlib import Path

from study.errors import StudyError


class RecordingError(StudyError):
    """A recorded session cannot be written or read as asked."""


class ParticipantExistsError(RecordingError):
    """Refusing to write over a participant's existing recordings (in ``folder``)."""

    def __init__(self, folder: Path, message: str) -> None:
        self.folder = folder
        super().__init__(message)


class NothingToResumeError(RecordingError):
    """Asked to resume a participant that has no recorded session."""


class RecordValidationError(RecordingError):
    """A record does not match its table's schema; nothing was written."""


class RecordConflictError(RecordingError):
    """A key already on disk was sent again with different content; the first stays."""
