"""One live process owns a study, across processes; a taken port is named.

The holder is a real second process (``tests/server/hold_study.py``); the
refusals are ``xvr serve`` itself as a process. Nothing here sleeps to prove
something: the tests wait on conditions (the holder printing that it holds,
the lock becoming free after SIGKILL) with a deadline.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from study.server.errors import StudyBusyError
from study.server.ownership import LOCK_FILE, StudyLock, live_holder

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.subprocess]

REPO = Path(__file__).resolve().parents[2]
HOLDER = Path(__file__).with_name("hold_study.py")


def wait_until(condition: Callable[[], bool], what: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def hold(data_dir: Path, study: str, port: int) -> subprocess.Popen[str]:
    """A second process that takes the study's lock and keeps it until killed."""
    process = subprocess.Popen(
        [sys.executable, str(HOLDER), str(data_dir), study, str(port)],
        cwd=REPO, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert process.stdout is not None
    assert process.stdout.readline().strip() == "held", "the holder did not take the lock"
    return process


@pytest.fixture
def holders() -> Iterator[list[subprocess.Popen[str]]]:
    started: list[subprocess.Popen[str]] = []
    yield started
    for process in started:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=30)


def serve(data_dir: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    command = [
        sys.executable, "-m", "study.cli", "serve", "--study", "owned",
        "--data-dir", str(data_dir), "--ledger", str(data_dir / "ledger.jsonl"), *extra,
    ]  # fmt: skip
    return subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=120)


def test_a_second_process_is_refused_with_the_holder_and_sigkill_frees_the_study(
    tmp_path: Path, holders: list[subprocess.Popen[str]]
) -> None:
    holder = hold(tmp_path, "owned", 48765)
    holders.append(holder)
    with pytest.raises(StudyBusyError) as refused:
        StudyLock.acquire(tmp_path, "owned", host="127.0.0.1", port=0)
    message = str(refused.value)
    assert f"pid {holder.pid}" in message and socket.gethostname() in message
    assert "127.0.0.1:48765" in message and f"kill {holder.pid}" in message
    seen = live_holder(tmp_path, "owned")
    assert seen is not None and (seen.pid, seen.port) == (holder.pid, 48765)

    # xvr serve itself refuses before loading anything or touching the ledger.
    result = serve(tmp_path, "--participant", "3", "--port", "0")
    assert result.returncode == 2
    assert f"pid {holder.pid}" in result.stderr and "127.0.0.1:48765" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "ledger.jsonl").exists() and not (tmp_path / "owned" / "P003").exists()

    holder.send_signal(signal.SIGKILL)  # a crash: the kernel drops the lock
    holder.wait(timeout=30)
    assert live_holder(tmp_path, "owned") is None
    lock = StudyLock.acquire(tmp_path, "owned", host="127.0.0.1", port=9)
    recorded = json.loads((tmp_path / "owned" / LOCK_FILE).read_text())
    assert (recorded["pid"], recorded["port"]) == (os.getpid(), 9)
    lock.release()
    assert live_holder(tmp_path, "owned") is None


def test_a_taken_port_is_named_with_its_holder_and_port_0_offered(
    tmp_path: Path, holders: list[subprocess.Popen[str]]
) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = serve(tmp_path, "--port", str(port))
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in result.stderr, lines
        assert f"port {port} on 127.0.0.1 is already in use by another program" in lines[0]
        assert "--port 0" in lines[0]

        # The same port held by an xvr serve of this data folder (its lock names the port).
        holders.append(hold(tmp_path, "elsewhere", port))
        result = serve(tmp_path, "--port", str(port))
        assert result.returncode == 2
        assert "in use by another xvr serve (study elsewhere, pid" in result.stderr
        assert "--port 0" in result.stderr
    assert not (tmp_path / "owned" / "P001").exists()


def test_lock_holds_for_the_server_and_is_freed_at_stop(tmp_path: Path) -> None:
    import asyncio

    from study.server.launch import start_study_server
    from tests.fixtures import synthetic_inputs

    inputs = synthetic_inputs(study="owned")

    async def scenario() -> None:
        server = await start_study_server("owned", [1], data_dir=tmp_path, inputs=inputs)
        holder = live_holder(tmp_path, "owned")
        assert holder is not None and (holder.pid, holder.port) == (os.getpid(), server.port)
        with pytest.raises(StudyBusyError):
            await start_study_server("owned", [2], data_dir=tmp_path, inputs=inputs)
        assert not (tmp_path / "owned" / "P002").exists()  # refused before any folder
        await server.stop()
        assert live_holder(tmp_path, "owned") is None

    asyncio.run(asyncio.wait_for(scenario(), 60))
