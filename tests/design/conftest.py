"""Shared fixtures: a synthetic scenario set (no policy needed) for the counterbalancing tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch

from study.design.scenario_file import Difficulty, Expected, Scenario, ScenarioSet
from study.nav.geometry import Obstacle, Pose, Scene

HASH = "sha256:" + "0" * 64


def synthetic_scenario(scenario_id: str, kind: str, set_index: int | None) -> Scenario:
    obstacle = Obstacle("o1", "box", "box", 2.0, 0.0, 0.0, 0.5, 0.5, 0.5)
    scene = Scene(start=Pose(0, 0, 0), goal=(4.0, 0.0), obstacles=(obstacle,), id=scenario_id)
    expected = Expected(
        path=(Pose(0, 0, 0),),
        halt_step=0,
        importance=(1.0,),
        ranking=("o1",),
        ranks=(1.0,),
        ties=0,
        min_gap=0.0,
    )
    return Scenario(
        id=scenario_id,
        kind=kind,
        set_index=set_index,
        scene=scene,  # type: ignore[arg-type]
        observer=Pose(-3, 0, 0),
        expected=expected,
        difficulty=Difficulty(0, 0, 0, 1, 0),
    )


def synthetic_set(n_sets: int = 4, per_set: int = 12) -> ScenarioSet:
    study = tuple(
        synthetic_scenario(f"S{k * per_set + i + 1:02d}", "study", k + 1)
        for k in range(n_sets)
        for i in range(per_set)
    )
    training = tuple(synthetic_scenario(f"T{i}", "training", None) for i in (1, 2))
    return ScenarioSet(
        study=study, training=training, seed=0, policy_hash=HASH, protocol_hash=HASH, fov_deg=90.0
    )


@pytest.fixture
def scenario_set() -> ScenarioSet:
    return synthetic_set()


@pytest.fixture(autouse=True)
def one_torch_thread() -> Iterator[None]:
    """Single-state forward passes: torch's thread pool only adds contention on 2 shared cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
