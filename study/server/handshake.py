"""Who may connect: the link settings, the pairing token and the version rule of ``hello``.

Pure: :func:`check_hello` says why a ``hello`` is refused (protocol section 2), or None.
"""

from __future__ import annotations

import secrets
import ssl
from dataclasses import dataclass
from typing import Final

from study.server.codec import (
    MAX_FRAME_BYTES,
    PROTOCOL_VERSION,
    Hello,
    RefusalCode,
)

RECONNECT_DELAYS_S: Final = (0.5, 1.0, 2.0)
"""The headset's back-off between reconnects, then every last one (protocol section 4).

Told in every ``welcome`` (``reconnect_delays_s``), so no headset app copies it."""

SERVER_SILENCE_S: Final = 3.0
"""Seconds without a frame from the server after which a headset reconnects (section 3)."""

NOT_STARTED_REASON = (
    "no session has started yet: the experimenter starts it in the console "
    "(Before the session); connect again in a few seconds"
)


@dataclass(frozen=True)
class ServerConfig:
    """Network settings; ``token`` is the pairing token every headset must present."""

    token: str
    host: str = "127.0.0.1"
    port: int = 8765
    heartbeat_s: float = 1.0
    timeout_s: float = 10.0
    max_frame_bytes: int = MAX_FRAME_BYTES
    ssl_context: ssl.SSLContext | None = None
    """TLS for page and socket (``xvr serve --https``): ``https://`` and ``wss://``."""


def new_token() -> str:
    """A fresh pairing token: 16 URL-safe characters, easy to type on a headset."""
    return secrets.token_urlsafe(12)


def version_problem(protocol_version: str) -> tuple[RefusalCode, str] | None:
    """Why a headset speaking ``protocol_version`` is refused (the version rule), or None."""
    try:
        major, minor, _ = (int(part) for part in protocol_version.split("."))
        own_major, own_minor, _ = (int(part) for part in PROTOCOL_VERSION.split("."))
    except ValueError:
        return (
            RefusalCode.HELLO_REQUIRED,
            f"protocol_version {protocol_version!r} is not semver",
        )
    if major != own_major or minor > own_minor:
        return (
            RefusalCode.VERSION_MISMATCH,
            f"the headset speaks protocol {protocol_version}, "
            f"this server {PROTOCOL_VERSION}; "
            f"install an app for protocol {own_major}.x (x <= {own_minor}) or update the server",
        )
    return None


def check_hello(hello: Hello, *, token: str) -> tuple[RefusalCode, str] | None:
    """Why a ``hello`` is refused (version rule, then token), or None to accept it."""
    problem = version_problem(hello.protocol_version)
    if problem is not None:
        return problem
    if not secrets.compare_digest(hello.token.encode(), token.encode()):
        return RefusalCode.BAD_TOKEN, "the pairing token is wrong; use the token xvr serve printed"
    return None
