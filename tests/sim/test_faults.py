"""Fault injection: dropped connections and a killed server still give a complete dataset."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from study.recording.reader import read_table
from study.sim.study import SimulationSettings, simulate_async
from tests.sim.conftest import small_inputs, small_protocol

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_fifty_dropped_connections_lose_and_duplicate_nothing(tmp_path: Path) -> None:
    inputs = small_inputs(small_protocol(tmp_path, trials_per_block=2))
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
