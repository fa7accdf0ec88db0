"""Benchmarks of the recorder and the virtual headset's per-step and per-trial work.

Run: ``.venv/bin/python -m pytest benchmarks/bench_recording.py --benchmark-enable
--benchmark-only``. Results are written down in ``benchmarks/README.md``,
``docs/recording.md`` and ``docs/simulation.md``.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from study.nav.worlds import random_scene
from study.recording.folders import example_info
from study.recording.writer import SessionRecorder
from study.sim.headset import HeadsetCore
from study.sim.participant import SimulatedParticipant, TrialView, load_model
from tests.recording.helpers import record_full_trial
from tests.sim.test_headset_core import trial_message, welcome


@pytest.fixture
def recorder(tmp_path: Path) -> SessionRecorder:
    return SessionRecorder.open(tmp_path, "bench", "P001", info=example_info())


def test_record_one_trial_with_30_steps(benchmark, recorder) -> None:  # type: ignore[no-untyped-def]
    """begin, 30 steps, end: steps part + trial part + events part, each fsynced."""
    index = itertools.count(1)
    benchmark(lambda: record_full_trial(recorder, next(index)))


def test_log_one_event(benchmark, recorder) -> None:  # type: ignore[no-untyped-def]
    """One event line, group-committed (the default for streamed states)."""
    benchmark(lambda: recorder.log_event("headset", "state", {"step": 3}))


def test_simulated_participant_ranks_a_trial(benchmark) -> None:  # type: ignore[no-untyped-def]
    scene = random_scene(np.random.default_rng(0), n_obstacles=5)
    view = TrialView.of(
        scene,
        [scene.start] * 31,
        outline_widths=[0.9, 0.1, 0.4, 0.0, 0.2],
        halt_hit_index=[0, 1, -1],
    )
    person = SimulatedParticipant.create(load_model(), seed=0, number=1)
    index = itertools.count()
    benchmark(lambda: person.rank(view, phase="study", trial_index=next(index), attempt=1))


def test_virtual_headset_state_frame(benchmark) -> None:  # type: ignore[no-untyped-def]
    """One state: lidar cast of 360 rays in the 5-object scene and the JSON frame."""
    core = HeadsetCore(SimulatedParticipant.create(load_model(), seed=0, number=1))
    core.handle(welcome())
    core.handle(trial_message())
    assert core.trial is not None
    trial = core.trial
    benchmark(lambda: json.dumps(core._state(trial, 0.0).message, separators=(",", ":")))
