"""How the virtual headset reaches a server: whose certificate it trusts, and which failed
connections no retry can mend (said at once, with what to do, instead of retried).

``xvr serve --https`` serves a self-signed certificate kept in the data root
(:func:`study.data_root.certificates`). A headset simulated on the same computer
trusts that certificate by default; from elsewhere, ``--cafile`` names a copy.
"""

from __future__ import annotations

import asyncio
import contextlib
import ssl
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

from study import data_root
from study.server.certificate import CERT_FILE

TLS_PROBE_S = 5.0
"""How long the check "does this ws:// server speak TLS?" waits for a TLS handshake."""


def study_certificate() -> Path:
    """Where ``xvr serve --https`` keeps the study's certificate (under the data root)."""
    return data_root.certificates() / CERT_FILE


def client_ssl_context(cafile: Path | None) -> ssl.SSLContext:
    """Verify a ``wss://`` server against ``cafile``; by default against the study's own
    certificate if this data root holds one, plus the system's trusted authorities."""
    context = ssl.create_default_context()
    chosen = cafile if cafile is not None else study_certificate()
    if cafile is not None or chosen.is_file():
        context.load_verify_locations(cafile=str(chosen))
    return context


def swapped_scheme(url: str) -> str:
    """``url`` with ``ws://`` and ``wss://`` exchanged."""
    parts = urlsplit(url)
    return urlunsplit(parts._replace(scheme="wss" if parts.scheme == "ws" else "ws"))


async def lasting_failure(url: str, exc: BaseException) -> str | None:
    """Why connecting to ``url`` failed for good (with what to do), or None if a retry may
    mend it (the server not up yet, a dropped line). A ``ws://`` server that hangs up at
    once is asked whether it speaks TLS."""
    import aiohttp

    cause = known_failure(url, exc)
    hung_up = isinstance(exc, aiohttp.ServerDisconnectedError)
    if cause is None and hung_up and url.startswith("ws://") and await speaks_tls(url):
        cause = f"this server speaks TLS: use {swapped_scheme(url)}"
    return cause


def known_failure(url: str, exc: BaseException) -> str | None:
    """The lasting failures :func:`lasting_failure` knows from the error alone."""
    import aiohttp

    if isinstance(exc, aiohttp.ClientConnectorCertificateError):
        return (
            f"the certificate of {url} is not trusted ({exc.certificate_error}); pass --cafile "
            f"with the study's certificate (on the computer running xvr serve: "
            f"DATA_ROOT/certs/{CERT_FILE}), or run headset-sim with that data root"
        )
    if isinstance(exc, (aiohttp.ClientConnectorSSLError, ssl.SSLError)):
        if "WRONG_VERSION_NUMBER" in str(exc) or "record layer failure" in str(exc):
            return f"this server does not speak TLS: use {swapped_scheme(url)}"
        return f"the TLS handshake with {url} failed ({exc})"
    return None


async def speaks_tls(url: str, timeout_s: float = TLS_PROBE_S) -> bool:
    """Whether the server of ``url`` completes a TLS handshake (trusting any certificate)."""
    parts = urlsplit(url)
    if parts.hostname is None:
        return False
    context = ssl.create_default_context()
    context.check_hostname = False
    context.verify_mode = ssl.CERT_NONE
    port = parts.port or (443 if parts.scheme == "wss" else 80)
    try:
        _, writer = await asyncio.wait_for(
            asyncio.open_connection(parts.hostname, port, ssl=context), timeout_s
        )
    except (OSError, TimeoutError, ssl.SSLError):
        return False
    writer.close()
    with contextlib.suppress(OSError, ssl.SSLError):
        await writer.wait_closed()
    return True
