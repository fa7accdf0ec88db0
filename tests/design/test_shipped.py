"""The shipped design files: made with the shipped policy, complete, valid and balanced.

A failure of the policy-hash test means ``data/policy`` changed after the
scenarios were generated: regenerate with the commands in docs/design.md.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections import Counter

import numpy as np
import pytest
import torch
from scipy.stats import rankdata

from study.design import DEFAULT_SCENARIOS_PATH, ScenarioSet, load_scenarios, participant_plan
from study.nav.geometry import Pose
from study.nav.world import World
from study.policy.network import LoadedPolicy, load_policy
from study.protocol import default_nav_settings, load_protocol
from study.xai import Explainer, object_importance, postprocess, vanilla_gradient

ORDERS_PATH = DEFAULT_SCENARIOS_PATH.parent / "orders.csv"
PROTOCOL = load_protocol()


@pytest.fixture(scope="module")
def shipped() -> ScenarioSet:
    return load_scenarios()


@pytest.fixture(scope="module")
def policy() -> LoadedPolicy:
    return load_policy()


def test_made_with_the_shipped_policy_and_protocol(shipped: ScenarioSet, policy) -> None:
    assert shipped.policy_hash == policy.content_hash, (
        "data/policy changed after the scenarios were generated; regenerate them "
        "(docs/design.md, 'Regenerating')"
    )
    assert shipped.protocol_binding == PROTOCOL.scenario_binding, (
        "the protocol's navigation, timing, attribution or design counts changed after the "
        "scenarios were generated; regenerate them (docs/design.md, 'Regenerating')"
    )


def test_counts_sets_and_ids(shipped: ScenarioSet) -> None:
    assert len(shipped.study) == 48 and len(shipped.training) == 2
    assert [len(ids) for ids in shipped.sets] == [12, 12, 12, 12]
    assert len({s.id for s in (*shipped.study, *shipped.training)}) == 50


@pytest.mark.slow
def test_drives_replay_without_collision_and_ground_truth_matches(
    shipped: ScenarioSet, policy: LoadedPolicy
) -> None:
    explainer = Explainer(policy.actor)
    for s in (*shipped.training, *shipped.study):
        world = World(s.scene, default_nav_settings())
        pose = s.scene.start
        for step in range(PROTOCOL.timing.drive_steps):
            with torch.no_grad():
                action = policy.actor(torch.as_tensor(world.state(pose))).numpy()
            pose = world.move(pose, action)
            assert not world.collides(pose), f"{s.id} collides at step {step}"
        halt = s.expected.halt_pose
        scan = world.scan(halt)
        explained = explainer.explain(world.state(halt, scan), scan.distances, scan.hit_index, 5)
        np.testing.assert_allclose(s.expected_importance, explained.importance, atol=1e-6)
        assert s.expected.ties == 0
        assert np.count_nonzero(np.array(s.expected_importance) == 0) <= 1


def test_every_ground_truth_keeps_its_ranking_under_every_move_of_the_halt_grid(
    shipped: ScenarioSet, policy: LoadedPolicy
) -> None:
    """The gate's goal, rechecked by torch autograd: 26 moves of +-1 cm, +-1 deg per halt pose."""
    step, turn = 0.01, math.radians(1.0)
    grid = [o for o in itertools.product((-1, 0, 1), repeat=3) if o != (0, 0, 0)]
    assert shipped.settings["min_halt_stability"] == 1.0
    assert shipped.settings["stability_position_m"] == step
    for s in (*shipped.training, *shipped.study):
        world = World(s.scene, default_nav_settings())
        halt = s.expected.halt_pose
        c, si = math.cos(halt.yaw), math.sin(halt.yaw)
        poses = [
            Pose(
                halt.x + (c * a - si * b) * step,
                halt.y + (si * a + c * b) * step,
                halt.yaw + t * turn,
            )
            for a, b, t in grid
        ]
        scans = [world.scan(p) for p in poses]
        states = np.stack([world.state(p, scan) for p, scan in zip(poses, scans, strict=True)])
        g_star, _ = postprocess(vanilla_gradient(policy.actor, states)[:, :15])
        importance = object_importance(
            g_star,
            np.stack([scan.distances for scan in scans]),
            np.stack([scan.hit_index for scan in scans]),
            5,
        )
        ranks = rankdata(-importance.astype(np.float64), method="average", axis=1)
        assert (ranks == np.array(s.expected.ranks)).all(), s.id
        assert s.stability is not None and s.stability.halt.ranking_kept == 1.0, s.id
        assert s.stability.start.perturbations == 6


def test_sets_are_balanced_for_difficulty(shipped: ScenarioSet) -> None:
    for name, entry in shipped.balance["by_feature"].items():
        assert entry["max_smd"] < 0.5, name
        assert entry["kruskal_p"] > 0.5, name


def test_orders_csv_is_the_plan_of_the_shipped_scenarios(shipped: ScenarioSet) -> None:
    rows = list(csv.DictReader(ORDERS_PATH.open(encoding="utf-8")))
    assert len(rows) == 96
    seed = int(rows[0]["study_seed"])
    for row in rows:
        plan = participant_plan(int(row["participant"]), shipped, seed)
        block = plan.blocks[int(row["block_position"]) - 1]
        assert row["condition"] == block.condition
        assert int(row["scenario_set"]) == block.scenario_set
        assert tuple(row[f"trial_{i:02d}"] for i in range(1, 13)) == block.scenario_ids
    assert set(Counter((r["condition"], r["scenario_set"]) for r in rows).values()) == {6}
