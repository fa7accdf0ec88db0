"""Benchmarks of the study design: one candidate scenario, a small scenario set, the plans.

Run: ``.venv/bin/python -m pytest benchmarks/bench_design.py --benchmark-enable
--benchmark-only``. Results are written down in ``benchmarks/README.md`` and
``docs/design.md``. A seeded random actor stands in for the shipped policy, so
the numbers do not depend on whether ``data/policy`` exists.
"""

from __future__ import annotations

import pytest

from study.design.orders import participant_plan
from study.design.scenario_file import ScenarioSet
from study.design.scenarios import generate_scenarios
from study.nav.world import World
from study.nav.worlds import random_scene
from study.policy.network import ActorNetwork, random_actor
from study.protocol import default_nav_settings, load_protocol
from study.xai import Explainer

PROTOCOL = load_protocol()


@pytest.fixture(scope="module")
def actor() -> ActorNetwork:
    return random_actor(0)


def test_policy_drive_30_steps(benchmark, actor: ActorNetwork) -> None:
    """The validity drive of one candidate: 30 scans, states and forward passes."""
    import numpy as np

    from study.design.scenarios import drive

    world = World(random_scene(np.random.default_rng(2), n_obstacles=5), default_nav_settings())
    explainer = Explainer(actor)
    result = benchmark(drive, world, explainer, PROTOCOL.timing.drive_steps)
    assert len(result.path) >= 2


def test_generate_8_study_2_training(benchmark, actor: ActorNetwork) -> None:
    """Everything ``xvr design generate`` does except loading the policy and writing the file."""

    def run() -> ScenarioSet:
        return generate_scenarios(
            actor, seed=1, protocol=PROTOCOL, policy_hash="sha256:" + "0" * 64, study_count=8
        )

    scenarios = benchmark.pedantic(run, rounds=3, iterations=1)
    assert len(scenarios.study) == 8


def test_participant_plans_24(benchmark) -> None:
    from tests.design.conftest import synthetic_set

    scenarios = synthetic_set()
    plans = benchmark(lambda: [participant_plan(p, scenarios, 7) for p in range(1, 25)])
    assert len(plans) == 24
