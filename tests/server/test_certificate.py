"""``xvr serve --https``: the kept self-signed certificate, and a real TLS server with it."""

from __future__ import annotations

import asyncio
import datetime as dt
import hashlib
import json
import ssl
import stat
from pathlib import Path
from urllib.parse import urlsplit

import aiohttp
import pytest
from cryptography import x509

from study.server.certificate import (
    RENEW_BEFORE,
    VALIDITY,
    CertificateError,
    ensure_certificate,
    names_in,
)
from study.server.hosts import local_names

NAMES = ("xvr-lab.local", "192.168.1.20", "localhost", "127.0.0.1", "::1")


def stdlib_fingerprint(cert_path: Path) -> str:
    """The SHA-256 fingerprint as Python's ssl module computes it from the PEM file."""
    der = ssl.PEM_cert_to_DER_cert(cert_path.read_text())
    return ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())


def test_certificate_names_the_addresses_and_its_key_stays_private(tmp_path: Path) -> None:
    cert = ensure_certificate(tmp_path / "certs", NAMES)
    assert cert.created and cert.replaced is None
    assert set(names_in(cert.cert_path.read_bytes())) == set(NAMES)
    assert cert.fingerprint == stdlib_fingerprint(cert.cert_path)
    assert stat.S_IMODE(cert.key_path.stat().st_mode) == 0o600
    parsed = x509.load_pem_x509_certificate(cert.cert_path.read_bytes())
    assert parsed.extensions.get_extension_for_class(x509.BasicConstraints).value.ca is False
    assert parsed.not_valid_after_utc - parsed.not_valid_before_utc > VALIDITY - dt.timedelta(1)


def test_certificate_is_reused_across_restarts(tmp_path: Path) -> None:
    first = ensure_certificate(tmp_path, NAMES)
    again = ensure_certificate(tmp_path, NAMES[2:])  # a subset: still covered
    assert not again.created
    assert again.fingerprint == first.fingerprint
    assert again.cert_path.read_bytes() == first.cert_path.read_bytes()


def test_a_new_address_makes_a_new_certificate_with_both_and_the_same_key(tmp_path: Path) -> None:
    first = ensure_certificate(tmp_path, NAMES)
    key_before = first.key_path.read_bytes()
    moved = ensure_certificate(tmp_path, ("10.0.0.7", "localhost"))
    assert moved.created and moved.replaced == first.fingerprint
    assert moved.fingerprint != first.fingerprint
    assert set(moved.names) == {*NAMES, "10.0.0.7"}
    assert moved.key_path.read_bytes() == key_before  # a public-key pin survives


def test_a_certificate_near_its_end_is_renewed(tmp_path: Path) -> None:
    first = ensure_certificate(tmp_path, NAMES)
    later = dt.datetime.now(dt.UTC) + VALIDITY - RENEW_BEFORE + dt.timedelta(days=1)
    renewed = ensure_certificate(tmp_path, NAMES, now=later)
    assert renewed.created and renewed.replaced == first.fingerprint
    assert renewed.not_after > first.not_after


def test_a_damaged_key_is_refused_with_what_to_do(tmp_path: Path) -> None:
    ensure_certificate(tmp_path, NAMES)
    (tmp_path / "server.key").write_text("not a key")
    with pytest.raises(CertificateError, match="delete a damaged one"):
        ensure_certificate(tmp_path, NAMES)


def test_local_names_bound_to_one_address_name_it_and_loopback() -> None:
    assert local_names("192.168.1.20") == ("192.168.1.20", "localhost", "127.0.0.1", "::1")
    everything = local_names("0.0.0.0")
    assert {"localhost", "127.0.0.1"} <= set(everything) and len(everything) > 3


@pytest.mark.network
def test_https_server_serves_page_and_wss_with_the_pinned_certificate(tmp_path: Path) -> None:
    from study.client import add_client_routes
    from study.server.launch import start_study_server
    from tests.fixtures import reduced_protocol, synthetic_inputs

    cert = ensure_certificate(tmp_path / "certs", local_names("127.0.0.1"))
    inputs = synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=1), study="tlstest")

    async def scenario() -> tuple[int, dict[str, object], str]:
        server = await start_study_server(
            "tlstest",
            [1],
            data_dir=None,
            inputs=inputs,
            ssl_context=cert.ssl_context(),
            client=add_client_routes,  # xvr serve mounts the participant page the same way
        )
        # The client trusts exactly this certificate (and checks the host name 127.0.0.1).
        trust = ssl.create_default_context(cafile=str(cert.cert_path))
        try:
            assert server.url.startswith("wss://127.0.0.1:")
            async with aiohttp.ClientSession() as client:
                page_url = f"{server.origin_for('127.0.0.1')}/client/?token={server.token}"
                async with client.get(page_url, ssl=trust) as page:
                    status = page.status
                    assert "/client/js/app.js" in await page.text()  # the participant page
                # The certificate served, read off a TLS connection that trusts only it.
                address = urlsplit(server.origin_for("127.0.0.1"))
                _, writer = await asyncio.open_connection(address.hostname, address.port, ssl=trust)
                served = writer.get_extra_info("ssl_object").getpeercert(binary_form=True)
                writer.close()
                async with client.ws_connect(server.url, ssl=trust) as ws:
                    hello = {
                        "type": "hello", "protocol_version": "1.2.0", "app_version": "t",
                        "device_id": "tls", "token": server.token,
                    }  # fmt: skip
                    await ws.send_str(json.dumps(hello))
                    welcome = json.loads((await ws.receive(timeout=30)).data)
        finally:
            await server.stop()
        return status, welcome, ":".join(f"{b:02X}" for b in hashlib.sha256(served).digest())

    status, welcome, pinned = asyncio.run(scenario())
    assert status == 200
    assert welcome["type"] == "welcome" and welcome["participant"] == "P001"
    assert pinned == cert.fingerprint  # what a native app compares with the printed one
