"""The virtual headset leaves VR mid-drive against a real server: the drive is seen again."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from study.recording.reader import read_table
from study.server.launch import confirm_consent, start_study_server
from study.sim.headset import Absence, HeadsetCore
from study.sim.link import HeadsetOptions, run_headset
from study.sim.participant import SimulatedParticipant, load_model
from study.sim.study import dataset_problems
from tests.fixtures import reduced_protocol, synthetic_inputs

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_a_drive_the_participant_left_is_recorded_as_repeated_and_seen_again(
    tmp_path: Path,
) -> None:
    inputs = synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=2))

    async def run() -> None:
        server = await start_study_server(
            "simtest", [1], data_dir=tmp_path, inputs=inputs, clock_speed=20.0
        )
        try:
            await confirm_consent(server, "scripted consent (test)")
            (runtime,) = server.runtimes
            first_study_trial = next(t for t in runtime.session.ctx.plan.trials if t.block == 1)
            core = HeadsetCore(
                SimulatedParticipant.create(load_model(), seed=0, number=1),
                protocol=inputs.protocol,
                absence=Absence(first_study_trial.trial_id, at_step=7, away_s=2.0),
            )
            options = HeadsetOptions(
                url=server.url, token=server.token, participant_id="P001", speed=200.0
            )
            stats = await asyncio.wait_for(run_headset(core, options), timeout=300)
            assert stats.finished == "done" and stats.errors == []
            await asyncio.wait_for(server.wait_done(), timeout=30)
            plan = runtime.session.ctx.plan
        finally:
            await server.stop()
        folder = tmp_path / "simtest" / "P001"
        assert dataset_problems(folder, plan) == []
        trials = read_table(folder, "trials").to_pylist()
        attempts = [t for t in trials if t["trial_index"] == first_study_trial.trial_index
                    and t["phase"] == "study"]  # fmt: skip
        assert [(t["attempt"], t["status"]) for t in attempts] == [
            (1, "repeated"),
            (2, "completed"),
        ]
        assert attempts[0]["seen_drive_fraction"] == pytest.approx(7 / 30)
        assert attempts[0]["seen_hold_fraction"] == 0.0
        completed = [t for t in trials if t["status"] == "completed"]
        assert {(t["seen_drive_fraction"], t["seen_hold_fraction"]) for t in completed} == {
            (1.0, 1.0)
        }
        events = read_table(folder, "events").to_pylist()
        presence = [json.loads(e["payload"])["present"] for e in events if e["kind"] == "presence"]
        assert presence[-2:] == [False, True]
        assert [e["kind"] for e in events].count("away_repeat") == 1

    asyncio.run(run())
