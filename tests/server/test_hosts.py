"""One rule for what a bound host means: loopback only, or every interface."""

from __future__ import annotations

import argparse
from pathlib import Path
from types import SimpleNamespace

import pytest

from study.serve_cli import allowed_host, print_addresses, serving_certificate
from study.server.hosts import binds_every_interface, is_loopback


@pytest.mark.parametrize(
    ("address", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.3.2.1", True),
        ("::1", True),
        ("::1%lo", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.168.1.20", False),
        ("lab-pc.local", False),
        ("", False),
        (None, False),
    ],
)
def test_is_loopback(address: str | None, loopback: bool) -> None:
    assert is_loopback(address) is loopback


def test_every_interface_is_the_wildcard_binds_only() -> None:
    assert all(map(binds_every_interface, ("0.0.0.0", "::", "")))
    assert not any(map(binds_every_interface, ("127.0.0.1", "192.168.1.20", "localhost")))


def test_a_loopback_address_beyond_127_0_0_1_gets_no_certificate(tmp_path: Path) -> None:
    args = argparse.Namespace(https=None, host="127.0.0.2", cert_dir=tmp_path)
    assert serving_certificate(args) is None
    assert not any(tmp_path.iterdir())


def test_the_console_address_carries_the_console_token_on_loopback_too(
    capsys: pytest.CaptureFixture[str],
) -> None:
    server = SimpleNamespace(
        token="T0KEN",
        runtimes=[],
        origin_for=lambda host: f"http://{host}:8765",
        url_for=lambda host: f"ws://{host}:8765/ws/headset",
        console_url=lambda host: f"http://{host}:8765/?token=C0NSOLE",
    )
    print_addresses(server, "127.0.0.2")  # type: ignore[arg-type]
    loopback = capsys.readouterr()
    assert "experimenter console: http://127.0.0.2:8765/?token=C0NSOLE\n" in loopback.out
    assert "loopback only" in loopback.out and "same network" not in loopback.out
    assert "WARNING" not in loopback.err
    print_addresses(server, "0.0.0.0")  # type: ignore[arg-type]
    lab = capsys.readouterr()
    assert "experimenter console: http://127.0.0.1:8765/?token=C0NSOLE\n" in lab.out
    assert "same network" in lab.out
    # Plain HTTP beyond loopback: the tokens go in clear and the Quest Browser refuses WebXR.
    assert "in clear" in lab.err and "WebXR" in lab.err


def test_allow_host_takes_dns_names_and_refuses_the_rest_as_it_is_parsed(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from study.cli import main

    assert allowed_host("Lab-PC.Example.org.") == "lab-pc.example.org"
    assert allowed_host("10.0.0.5") == "10.0.0.5"
    for bad in ("*.example.org", "https://lab-pc", "lab-pc:8765", "lab pc", ""):
        with pytest.raises(SystemExit) as refused:  # before the loading, the imports
            main(["serve", "--allow-host", bad, "--port", "0"])
        assert refused.value.code == 2
        (line,) = [s for s in capsys.readouterr().err.splitlines() if "error" in s]
        assert line.endswith(
            f"argument --allow-host: {bad!r} is not a DNS name: give one name (e.g. "
            "lab-pc.example.org), without scheme, port, path or wildcard; repeat the option "
            "for more"
        )


def test_the_certificate_names_the_allowed_hosts(tmp_path: Path) -> None:
    from cryptography import x509

    args = argparse.Namespace(
        https=True, host="127.0.0.1", cert_dir=tmp_path, allow_host=["lab-pc.example.org"]
    )
    certificate = serving_certificate(args)
    assert certificate is not None
    loaded = x509.load_pem_x509_certificate(certificate.cert_path.read_bytes())
    names = loaded.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "lab-pc.example.org" in names.get_values_for_type(x509.DNSName)
