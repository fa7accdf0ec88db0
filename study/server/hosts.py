"""What a bound host means: this computer only (loopback), or every interface.

The one place for the host lists that decide HTTPS by default beyond loopback,
whether the console asks for the pairing token, the certificate's names, and
the addresses ``xvr serve`` prints. Pure.
"""

from __future__ import annotations

import ipaddress

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
"""The names of this computer alone (also put in every certificate)."""
EVERY_INTERFACE = ("0.0.0.0", "::", "")
"""Bind addresses that listen on every interface (lab network and loopback)."""


def is_loopback(host: str | None) -> bool:
    """Whether a host name or socket address reaches this computer only.

    ``localhost``, ``127.0.0.0/8`` and ``::1`` (a zone suffix ``%lo`` allowed);
    an address bound to every interface is not loopback.

    >>> is_loopback("127.0.0.1"), is_loopback("::1%lo"), is_loopback("0.0.0.0")
    (True, True, False)
    """
    if not host:
        return False
    try:
        return ipaddress.ip_address(host.split("%")[0]).is_loopback
    except ValueError:
        return host == "localhost"


def binds_every_interface(host: str) -> bool:
    """Whether binding ``host`` listens on every interface (``0.0.0.0``, ``::`` or empty)."""
    return host in EVERY_INTERFACE
