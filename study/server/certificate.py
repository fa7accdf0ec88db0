"""The self-signed certificate of ``xvr serve --https``, kept so the headset trusts it once.

WebXR needs a secure context and ``http://<lab-pc-ip>`` is not one, so beyond
loopback the server speaks HTTPS and WSS with a certificate it makes itself
(``cryptography``; ECDSA P-256). It is kept in ``data/certs/``
(``server.crt``, ``server.key``) and reused on every start while it is valid
and names every address the server is reached at: its SHA-256 fingerprint,
which a native app pins, and the Quest Browser's one-time "Proceed" survive
restarts. A new address or an expiry within :data:`RENEW_BEFORE` makes a new
certificate with the same key (the union of old and new names), and the
server says so: the headset must "Proceed" again and pinned apps take the
new fingerprint.

:func:`make_certificate`, :func:`fingerprint` and :func:`names_in` are pure;
:func:`ensure_certificate` reads and writes the folder; the names to put in
it are :func:`study.server.hosts.local_names`.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import ipaddress
import os
import ssl
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from study.errors import StudyError
from study.server.hosts import unique_names

VALIDITY = dt.timedelta(days=825)
"""How long a certificate is valid (Apple platforms refuse a longer-lived TLS leaf)."""
RENEW_BEFORE = dt.timedelta(days=30)
CERT_FILE, KEY_FILE = "server.crt", "server.key"
SIGNING_ONLY = x509.KeyUsage(
    digital_signature=True, content_commitment=False, key_encipherment=False,
    data_encipherment=False, key_agreement=False, key_cert_sign=False,
    crl_sign=False, encipher_only=False, decipher_only=False,
)  # fmt: skip
"""An ECDSA server key signs the TLS handshake and nothing else."""


class CertificateError(StudyError):
    """The certificate folder cannot be read or written; the message says what to do."""


@dataclass(frozen=True)
class ServerCertificate:
    """A certificate on disk: its files, SHA-256 fingerprint, names, and whether it is new."""

    cert_path: Path
    key_path: Path
    fingerprint: str
    names: tuple[str, ...]
    not_after: dt.datetime
    created: bool
    replaced: str | None = None
    """The fingerprint of the certificate this one replaced, if any."""

    def ssl_context(self) -> ssl.SSLContext:
        """A server-side TLS context serving this certificate."""
        context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
        context.load_cert_chain(self.cert_path, self.key_path)
        return context


def fingerprint(cert_pem: bytes) -> str:
    """SHA-256 of the certificate's DER bytes, as browsers show it (``AB:12:...``)."""
    der = x509.load_pem_x509_certificate(cert_pem).public_bytes(serialization.Encoding.DER)
    return ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())


def _general_name(name: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(name))
    except ValueError:
        return x509.DNSName(name)


def names_in(cert_pem: bytes) -> tuple[str, ...]:
    """The DNS names and IP addresses a certificate's SAN extension names."""
    cert = x509.load_pem_x509_certificate(cert_pem)
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return ()
    dns = san.get_values_for_type(x509.DNSName)
    ips = [str(ip) for ip in san.get_values_for_type(x509.IPAddress)]
    return (*dns, *ips)


def make_certificate(
    names: Sequence[str], key: ec.EllipticCurvePrivateKey, now: dt.datetime
) -> bytes:
    """A self-signed server certificate (PEM) for ``names`` (host names and IP addresses)."""
    if not names:
        raise ValueError("a certificate needs at least one name")
    subject = x509.Name(
        [
            x509.NameAttribute(NameOID.COMMON_NAME, f"xvr study server {names[0]}"[:64]),
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "xvr (self-signed)"),
        ]
    )
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))  # a headset clock a little behind
        .not_valid_after(now + VALIDITY)
        .add_extension(
            x509.SubjectAlternativeName([_general_name(n) for n in names]), critical=False
        )
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .add_extension(SIGNING_ONLY, critical=True)
        .sign(key, hashes.SHA256())
    )
    return cert.public_bytes(serialization.Encoding.PEM)


def _load_key(path: Path) -> ec.EllipticCurvePrivateKey:
    key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CertificateError(f"{path} is not an EC key; delete {path.parent} to make a new one")
    return key


def ensure_certificate(
    folder: Path, names: Sequence[str], *, now: dt.datetime | None = None
) -> ServerCertificate:
    """The certificate in ``folder`` if valid and naming every one of ``names``, else a new one.

    A new certificate keeps the existing key (so a public-key pin survives) and
    names both the old and the new names. The key file is private to its owner (0600).
    """
    now = now or dt.datetime.now(dt.UTC)
    folder = Path(folder)
    cert_path, key_path = folder / CERT_FILE, folder / KEY_FILE
    old_pem: bytes | None = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if key_path.exists():
            key = _load_key(key_path)
            old_pem = cert_path.read_bytes() if cert_path.exists() else None
        else:
            key = ec.generate_private_key(ec.SECP256R1())
            pem_key = key.private_bytes(
                serialization.Encoding.PEM,
                serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption(),
            )
            descriptor = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(descriptor, "wb") as out:
                out.write(pem_key)
        if old_pem is not None:
            old = x509.load_pem_x509_certificate(old_pem)
            old_names = names_in(old_pem)
            fresh = old.not_valid_after_utc - now > RENEW_BEFORE
            if fresh and set(names) <= set(old_names) and old.public_key() == key.public_key():
                return ServerCertificate(
                    cert_path, key_path, fingerprint(old_pem), old_names,
                    old.not_valid_after_utc, created=False,
                )  # fmt: skip
            names = unique_names((*old_names, *names)) if fresh else unique_names(names)
        pem = make_certificate(unique_names(names), key, now)
        temporary = cert_path.with_suffix(".crt.part")
        temporary.write_bytes(pem)
        temporary.replace(cert_path)
    except (OSError, ValueError) as exc:
        raise CertificateError(
            f"cannot keep the server certificate in {folder}: {exc}; "
            "give a writable folder with --cert-dir, or delete a damaged one to make a new one"
        ) from exc
    cert = x509.load_pem_x509_certificate(pem)
    return ServerCertificate(
        cert_path, key_path, fingerprint(pem), names_in(pem), cert.not_valid_after_utc,
        created=True, replaced=fingerprint(old_pem) if old_pem is not None else None,
    )  # fmt: skip
