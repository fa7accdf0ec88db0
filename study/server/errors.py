"""Errors of the study server.

- :class:`ServeError`: the server cannot start as asked; the message says what to change.
- :class:`StudyBusyError`: another live process owns the study's data folder.
- :class:`PortInUseError`: the port to listen on is taken.
- :class:`InputsMismatchError`: the scenario file was made for another protocol.
"""

from __future__ import annotations

from study.errors import StudyError


class ServeError(StudyError):
    """The server cannot start as asked; the message says what to change."""


class StudyBusyError(ServeError):
    """Another live process (another ``xvr serve``) owns the study; it names the holder."""


class PortInUseError(ServeError):
    """The port is taken; the message says by whom if known, and offers ``--port 0``."""


class InputsMismatchError(ServeError):
    """The scenario file disagrees with the protocol (counts or content hash)."""
