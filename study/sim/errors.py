"""Errors of the simulation.

- :class:`SimulationError`: base class.
- :class:`HeadsetRefusedError`: the server refused the virtual headset for good.
- :class:`HeadsetConnectionError`: the virtual headset cannot reach the server.
"""

from __future__ import annotations

from study.errors import StudyError


class SimulationError(StudyError):
    """A simulation cannot run as asked."""


class HeadsetRefusedError(SimulationError):
    """The server refused the handshake (wrong token, version, no session)."""

    def __init__(self, code: str, reason: str) -> None:
        self.code = code
        super().__init__(f"the server refused the virtual headset ({code}): {reason}")


class HeadsetConnectionError(SimulationError, ConnectionError):
    """The virtual headset cannot reach the server: a cause no retry mends (an untrusted
    certificate, ws:// to a TLS server), or failures for longer than it waits."""
