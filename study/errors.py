"""Errors raised by the study runner.

Every error is a :class:`StudyError`; the message says what is wrong and what
to do about it, so the CLI can print it as a one-line reason.

- :class:`ProtocolError`: a study protocol file is malformed.
- :class:`SceneError`: a scenario or scene description is malformed.
- :class:`PolicyError`: a policy file is missing or unusable.
- :class:`ParticipantError`: a participant is not spelled like ``P007`` or ``7``.
"""

from __future__ import annotations


class StudyError(Exception):
    """Base class of every error the study runner raises for a user mistake."""


class ProtocolError(StudyError):
    """A study protocol file is malformed; the message names file, key path and expectation."""

    def __init__(self, file: str, key_path: str, problem: str) -> None:
        self.file = file
        self.key_path = key_path
        self.problem = problem
        super().__init__(f"{file}: at '{key_path}': {problem}")


class SceneError(StudyError):
    """A scenario or scene description is malformed."""


class PolicyError(StudyError):
    """A policy file is missing, unreadable or does not match the navigation state."""


class ParticipantError(StudyError):
    """A participant number or label is malformed (:mod:`study.participants`)."""
