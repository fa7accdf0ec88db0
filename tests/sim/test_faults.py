"""Fault injection: dropped connections and a killed server still give a complete dataset."""

from __future__ import annotations

import asyncio
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from study.protocol import load_protocol
from study.recording.reader import read_table
from study.recording.schema import read_session
from study.server.launch import plan_for
from study.sim.headset import HeadsetCore, HeadsetStats
from study.sim.link import HeadsetOptions, run_headset
from study.sim.participant import SimulatedParticipant, load_model
from study.sim.study import SimulationSettings, dataset_problems, simulate_async
from tests.fixtures import reduced_protocol, synthetic_inputs

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.subprocess]


def test_fifty_dropped_connections_lose_and_duplicate_nothing(tmp_path: Path) -> None:
    inputs = synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=2))
    settings = SimulationSettings(
        study="simtest", participants=1, out=tmp_path / "simtest", drop_rate=0.12, seed=3
    )
    report = asyncio.run(simulate_async(settings, inputs=inputs))
    (headset,) = report.headsets
    assert headset.drops >= 50
    assert headset.resent > 0  # some events were in flight when the line dropped
    assert report.complete, report.summary()
    trials = read_table(tmp_path / "simtest" / "P001", "trials").to_pylist()
    keys = [(t["phase"], t["trial_index"]) for t in trials]
    assert sorted(keys) == sorted(set(keys))  # one attempt per trial: nothing repeated
    assert len(keys) == 2 + 4 * 2
    steps = read_table(tmp_path / "simtest" / "P001", "steps")
    assert steps.num_rows == 30 * len(keys)
    events = read_table(tmp_path / "simtest" / "P001", "events")
    assert events.column("seq").to_pylist() == list(range(events.num_rows))


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def start_server(root: Path, protocol: Path, port: int, *, resume: bool) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "tests.sim.serve_small", str(root), str(protocol), str(port)]
    command += ["token-for-tests", *(["--resume"] if resume else [])]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None and process.stdout.readline().strip() == "ready"
    return process


def test_a_killed_server_resumed_with_resume_loses_and_duplicates_nothing(tmp_path: Path) -> None:
    protocol = reduced_protocol(tmp_path, trials_per_block=2)
    port = free_port()
    folder = tmp_path / "simtest" / "P001"

    async def run() -> HeadsetStats:
        server = start_server(tmp_path, protocol, port, resume=False)
        core = HeadsetCore(
            SimulatedParticipant.create(load_model(), seed=0, number=1),
            protocol=load_protocol(protocol),
        )
        options = HeadsetOptions(
            url=f"ws://127.0.0.1:{port}/ws/headset",
            token="token-for-tests",
            participant_id="P001",
            speed=200.0,
            max_reconnect_s=60.0,
        )
        headset = asyncio.create_task(run_headset(core, options))
        try:
            while len(list((folder / "trials").glob("*.parquet"))) < 4:
                await asyncio.sleep(0.01)
            server.send_signal(signal.SIGKILL)  # mid-session: the trial in progress is lost
            server.wait()
            server = await asyncio.to_thread(start_server, tmp_path, protocol, port, resume=True)
            stats = await asyncio.wait_for(headset, timeout=60)
            server.wait(timeout=30)
            return stats
        finally:
            headset.cancel()
            if server.poll() is None:
                server.kill()
                server.wait()

    stats = asyncio.run(run())
    assert stats.finished == "done" and stats.errors == []
    inputs = synthetic_inputs(protocol)
    assert dataset_problems(folder, plan_for(inputs, 1)) == []
    trials = read_table(folder, "trials").to_pylist()
    attempts = [(t["phase"], t["trial_index"], t["attempt"]) for t in trials]
    assert len(attempts) == len(set(attempts))
    session = read_session(folder)
    assert len(session["resumed_at"]) == 1
