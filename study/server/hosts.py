"""What a bound host means: this computer only (loopback), or every interface.

The one place for the host lists that decide HTTPS by default beyond loopback,
the certificate's names, the addresses ``xvr serve`` prints and the ``Host``
headers it answers (:func:`host_allowed`, against DNS rebinding). Pure, but
for :func:`local_names`, which asks the operating system.
"""

from __future__ import annotations

import contextlib
import ipaddress
import re
import socket
from collections.abc import Iterable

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


def unique_names(names: Iterable[str]) -> tuple[str, ...]:
    """``names`` without blanks and repeats, in their first order."""
    return tuple(dict.fromkeys(n for n in names if n))


def local_names(bound_host: str) -> tuple[str, ...]:
    """This computer's host names and addresses a headset may use to reach ``bound_host``.

    Bound to every interface: the host name (and its ``.local`` mDNS form), every
    address the name resolves to, the address of the default route's interface,
    and loopback; bound to one address: that address (or name) and loopback.
    """
    if not binds_every_interface(bound_host):
        return unique_names((bound_host, *LOOPBACK_NAMES))
    hostname = socket.gethostname()
    names = [hostname, f"{hostname.split('.')[0]}.local"]
    with contextlib.suppress(OSError):
        names.append(socket.getfqdn())
        for *_, address in socket.getaddrinfo(hostname, None):
            names.append(str(address[0]).split("%")[0])
    with contextlib.suppress(OSError), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        # Connecting a UDP socket sends nothing: it only picks the outgoing interface.
        probe.connect(("10.254.254.254", 1))
        names.append(probe.getsockname()[0])
    return unique_names((*names, *LOOPBACK_NAMES))


def host_name(host_header: str) -> str:
    """The name or address of a ``Host`` header: no port, no brackets, lower case.

    >>> host_name("[::1]:8765"), host_name("Lab-PC.local.:8765"), host_name("10.0.0.5")
    ('::1', 'lab-pc.local', '10.0.0.5')
    """
    text = host_header.strip().lower()
    if text.startswith("["):
        return text[1:].split("]", 1)[0]
    if text.count(":") == 1:
        text = text.split(":", 1)[0]
    return text.rstrip(".")


LABEL = r"[a-z0-9]([a-z0-9-]{0,61}[a-z0-9])?"
DNS_NAME = re.compile(rf"(?=.{{1,253}}$){LABEL}(\.{LABEL})*")
"""A DNS name as ``Host`` carries it, lower case, without port or trailing dot."""


def allowed_host_problem(name: str) -> str | None:
    """Why ``name`` cannot be an extra name the server answers to (``--allow-host``), or None.

    A name only: no scheme, port, path or wildcard (each would widen what a rebinding
    page may use); an IP address needs no ``--allow-host``.

    >>> allowed_host_problem("Lab-PC.example.org."), allowed_host_problem("10.0.0.5")
    (None, None)
    >>> ["not a DNS name" in allowed_host_problem(n) for n in ("*.lab.org", "http://lab", "lab:80")]
    [True, True, True]
    """
    text = name.strip().lower().rstrip(".")
    if DNS_NAME.fullmatch(text) or _is_address(text):
        return None
    return (
        f"{name!r} is not a DNS name: give one name (e.g. lab-pc.example.org), "
        "without scheme, port, path or wildcard; repeat the option for more"
    )


def _is_address(text: str) -> bool:
    try:
        ipaddress.ip_address(text.strip("[]"))
    except ValueError:
        return False
    return True


def host_allowed(host_header: str | None, names: Iterable[str], *, every_interface: bool) -> bool:
    """Whether a request's ``Host`` names this server, so no DNS rebinding brought it here.

    A rebinding page reaches the server under the attacker's own name, so a
    *name* must be one of ``names`` (loopback names, ``--host``, this computer's
    names and the addresses ``xvr serve`` prints: :func:`local_names`; and the
    names given with ``--allow-host``, for a DNS name the OS does not know). An
    *address* cannot be rebound: loopback and ``names`` always pass, and any
    address passes when the server listens on every interface (the OS may not
    list each address a lab network gives it). No ``Host`` at all (HTTP/1.0;
    every browser sends one) passes.

    >>> names = local_names("127.0.0.1")
    >>> host_allowed("localhost:8765", names, every_interface=False)
    True
    >>> host_allowed("evil.example:8765", names, every_interface=False)
    False
    >>> host_allowed("192.168.1.20:8765", names, every_interface=True)
    True
    """
    if host_header is None:
        return True
    name = host_name(host_header)
    allowed = {host_name(n) for n in names}
    if name in allowed:
        return True
    try:
        address = ipaddress.ip_address(name.split("%")[0])
    except ValueError:
        return False
    return address.is_loopback or every_interface
