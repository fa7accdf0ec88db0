"""``xvr serve`` refusing as a process: one line, naming what a lab needs to act on."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fixtures import random_policy
from tests.server.test_cli import serve, stop

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.subprocess]

REPO = Path(__file__).resolve().parents[2]


def printed(process: subprocess.Popen[str], pattern: str) -> str:
    """The first group of ``pattern`` in the server's output, read until it appears."""
    assert process.stdout is not None
    for line in process.stdout:
        match = re.search(pattern, line)
        if match:
            return match.group(1)
    raise AssertionError(f"never printed {pattern!r}; stderr: {process.stderr.read()}")  # type: ignore[union-attr]


def test_a_second_server_names_the_first_ones_console_as_it_printed_it(tmp_path: Path) -> None:
    random_policy(tmp_path / "policy")
    https = ["--https", "--cert-dir", str(tmp_path / "certs")]
    first = serve(tmp_path, *https, participant=None)
    try:
        console = printed(first, r"experimenter console: (\S+)")
        assert console.startswith("https://127.0.0.1:")
        second = subprocess.run(
            [sys.executable, "-m", "study.cli", "serve", "--study", "clitest", "--port", "0",
             "--data-dir", str(tmp_path / "raw"), "--ledger", str(tmp_path / "ledger.jsonl")],
            cwd=REPO, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        assert stop(first) == 0
    assert second.returncode == 2
    (line,) = second.stderr.strip().splitlines()
    assert "already served by another xvr serve" in line and f"(its console: {console})" in line
    lock = tmp_path / "raw" / "clitest" / ".xvr-serve.lock"
    assert lock.stat().st_mode & 0o777 == 0o600  # it holds the console's address and token
