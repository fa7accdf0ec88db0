"""``xvr serve --adb`` against a fake ``adb`` the test writes: attached, none attached, missing."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from pathlib import Path

import pytest

from study.server.adb import AdbError, AdbReverser, Device, device_problem, find_adb, parse_devices

REPO = Path(__file__).resolve().parents[2]
PAGE = "http://localhost:8765/client/?token=T"


class FakeAdb:
    """An ``adb`` script: ``devices`` lists the lines of ``devices.txt``; every call is logged."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.devices_file = folder / "devices.txt"
        self.calls_file = folder / "calls.txt"
        self.path = folder / "adb"
        self.path.write_text(
            "#!/bin/sh\n"
            f'echo "$@" >> "{self.calls_file}"\n'
            'if [ "$1" = devices ]; then\n'
            '  echo "* daemon not running; starting now at tcp:5037"\n'
            '  echo "List of devices attached"\n'
            f'  cat "{self.devices_file}" 2>/dev/null\n'
            "  echo\n"
            "fi\n"
        )
        self.path.chmod(0o755)
        self.attach()

    def attach(self, *lines: str) -> None:
        self.devices_file.write_text("".join(f"{line}\n" for line in lines))

    def calls(self) -> list[str]:
        return self.calls_file.read_text().splitlines() if self.calls_file.exists() else []


def check(reverser: AdbReverser) -> None:
    asyncio.run(reverser.check())


def test_parse_devices_skips_the_daemon_lines() -> None:
    output = (
        "* daemon not running; starting now at tcp:5037\n* daemon started successfully\n"
        "List of devices attached\n2G0YC1ZF8B0123\tdevice\nABC\tunauthorized\n\n"
    )
    assert parse_devices(output) == [
        Device("2G0YC1ZF8B0123", "device"),
        Device("ABC", "unauthorized"),
    ]
    assert device_problem(Device("ABC", "unauthorized")) is not None
    assert "Allow USB debugging" in (device_problem(Device("ABC", "unauthorized")) or "")
    assert device_problem(Device("X", "device")) is None


def test_an_attached_headset_gets_the_port_reversed_once(tmp_path: Path) -> None:
    adb = FakeAdb(tmp_path)
    adb.attach("2G0YC1ZF8B0123\tdevice")
    said: list[str] = []
    reverser = AdbReverser(str(adb.path), 8765, PAGE, said.append)
    check(reverser)
    check(reverser)  # still attached: nothing again
    assert adb.calls() == ["devices", "-s 2G0YC1ZF8B0123 reverse tcp:8765 tcp:8765", "devices"]
    assert len(said) == 1 and PAGE in said[0] and "done" in said[0]


def test_no_headset_is_said_once_and_a_late_one_is_reversed(tmp_path: Path) -> None:
    adb = FakeAdb(tmp_path)
    said: list[str] = []
    reverser = AdbReverser(str(adb.path), 8765, PAGE, said.append)
    check(reverser)
    check(reverser)
    assert said == [said[0]] and "no headset attached over USB" in said[0]
    assert not any("reverse" in call for call in adb.calls())
    adb.attach("ABC\tunauthorized")
    check(reverser)
    assert "has not allowed USB debugging" in said[-1]
    adb.attach("ABC\tdevice")
    check(reverser)
    assert adb.calls()[-1] == "-s ABC reverse tcp:8765 tcp:8765"
    adb.attach()  # unplugged (the mapping is gone with the link) ...
    check(reverser)
    adb.attach("ABC\tdevice")  # ... and plugged in again: reversed again
    check(reverser)
    assert [c for c in adb.calls() if "reverse" in c] == ["-s ABC reverse tcp:8765 tcp:8765"] * 2
    assert any("left USB" in line for line in said)


def test_missing_adb_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(AdbError, match="apt-get install adb"):
        find_adb()


@pytest.mark.slow
@pytest.mark.subprocess
def test_serve_adb_without_adb_exits_with_the_reason(tmp_path: Path) -> None:
    env = {**os.environ, "PATH": str(tmp_path)}  # no adb anywhere
    result = subprocess.run(
        [sys.executable, "-m", "study.cli", "serve", "--adb", "--port", "0",
         "--data-dir", str(tmp_path / "raw")],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    assert "--adb needs the adb program" in result.stderr
    assert "apt-get install adb" in result.stderr


def serve_until_console_line(tmp_path: Path, env: dict[str, str], *extra: str) -> list[str]:
    """Start ``xvr serve`` (console chooses the participant), read its start-up lines, stop it.

    Both streams, as a terminal shows them: the addresses go to stdout, the adb watcher's
    lines to stderr with the log records (above the status line)."""
    command = [
        sys.executable, "-m", "study.cli", "serve", "--port", "0", "--token", "adb-pairing-token",
        "--data-dir", str(tmp_path / "raw"), "--ledger", str(tmp_path / "ledger.jsonl"),
        "--cert-dir", str(tmp_path / "certs"), *extra,
    ]  # fmt: skip
    process = subprocess.Popen(
        command, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines: list[str] = []
    try:
        assert process.stdout is not None
        for line in process.stdout:
            lines.append(line.strip())
            if line.strip().startswith("adb: headset"):  # the watcher's first word on the headset
                break
        else:
            raise AssertionError(f"stopped early: {lines}")
    finally:
        process.terminate()
        process.wait(timeout=60)
    return lines


@pytest.mark.slow
@pytest.mark.network
@pytest.mark.subprocess
def test_serve_https_adb_prints_the_page_and_reuses_the_kept_certificate(tmp_path: Path) -> None:
    from study.server.certificate import ensure_certificate
    from study.server.hosts import local_names

    kept = ensure_certificate(tmp_path / "certs", local_names("127.0.0.1"))  # an earlier run's
    adb = FakeAdb(tmp_path)
    adb.attach("2G0YC1ZF8B0123\tdevice")
    env = {**os.environ, "PATH": f"{tmp_path}{os.pathsep}{os.environ['PATH']}"}
    lines = serve_until_console_line(tmp_path, env, "--https", "--adb")
    page = next(line for line in lines if line.startswith("participant page"))
    assert "https://localhost:" in page and page.endswith("/client/?token=adb-pairing-token")
    port = page.split("localhost:")[1].split("/")[0]
    assert f"-s 2G0YC1ZF8B0123 reverse tcp:{port} tcp:{port}" in adb.calls()
    # The headset's "Proceed" and a native app's pin still hold after the restart.
    assert f"certificate SHA-256: {kept.fingerprint}" in lines
    assert not any("a new certificate" in line for line in lines)
