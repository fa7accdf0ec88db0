"""The shipped design files: made with the shipped policy, complete, valid and balanced.

A failure of the policy-hash test means ``data/policy`` changed after the
scenarios were generated: regenerate with the commands in docs/design.md.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.stats import rankdata

from study.design import DEFAULT_SCENARIOS_PATH, ScenarioSet, load_scenarios, participant_plan
from study.design.heuristic import STRATEGIES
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


def torch_ranks(policy: LoadedPolicy, world: World, poses: list[Pose]) -> np.ndarray:
    """Average ranks (P, 5) of the importance at each pose, by torch autograd."""
    scans = [world.scan(p) for p in poses]
    states = np.stack([world.state(p, scan) for p, scan in zip(poses, scans, strict=True)])
    g_star, _ = postprocess(vanilla_gradient(policy.actor, states)[:, :15])
    importance = object_importance(
        g_star,
        np.stack([scan.distances for scan in scans]),
        np.stack([scan.hit_index for scan in scans]),
        5,
    )
    return np.asarray(rankdata(-importance.astype(np.float64), method="average", axis=1))


def halt_grid(halt: Pose, scale: float) -> list[Pose]:
    """The 26 moves of the halt pose by ``scale`` cm and ``scale`` deg (robot frame)."""
    step, turn = scale / 100, math.radians(scale)
    c, si = math.cos(halt.yaw), math.sin(halt.yaw)
    return [
        Pose(
            halt.x + (c * a - si * b) * step, halt.y + (si * a + c * b) * step, halt.yaw + t * turn
        )
        for a, b, t in itertools.product((-1, 0, 1), repeat=3)
        if (a, b, t) != (0, 0, 0)
    ]


def test_every_ground_truth_keeps_its_ranking_up_to_its_radius_of_at_least_2_cm_and_2_deg(
    shipped: ScenarioSet, policy: LoadedPolicy
) -> None:
    """The gate's goal, rechecked by torch autograd: the 26-move halt grid at every scale
    from 0.25 cm / 0.25 deg up to the stored radius (at least 2) keeps the full ranking,
    and the next scale changes it (or the radius is the 5 cm / 5 deg cap)."""
    assert shipped.settings["min_halt_stability"] == 1.0
    assert shipped.settings["min_stability_radius"] == 2.0
    assert (shipped.settings["stability_position_m"], shipped.settings["stability_yaw_deg"]) == (
        0.02,
        2.0,
    )
    for s in (*shipped.training, *shipped.study):
        assert s.stability is not None and s.stability.radius is not None, s.id
        radius = s.stability.radius
        assert 2.0 <= radius <= 5.0, s.id
        world = World(s.scene, default_nav_settings())
        halt = s.expected.halt_pose
        scales = [k / 4 for k in range(1, round(radius * 4) + 1)]
        poses = [p for scale in scales for p in halt_grid(halt, scale)]
        ranks = torch_ranks(policy, world, poses)
        assert (ranks == np.array(s.expected.ranks)).all(), s.id
        if radius < 5.0:
            beyond = torch_ranks(policy, world, halt_grid(halt, radius + 0.25))
            assert not (beyond == np.array(s.expected.ranks)).all(), s.id
        assert s.stability.halt.ranking_kept == 1.0, s.id
        assert s.stability.start.perturbations == 6


BEFORE_ANY_GATE = {"path": 0.175, "halt": 0.254}
"""Mean nearness taus of the 48 study scenarios of the set made before the first stability
gate (same seed 2026, policy and protocol; the file of commit 2ba3cd0): path 0.175, halt 0.2542."""


def test_the_gate_does_not_make_the_task_easier_than_before_any_gate(shipped: ScenarioSet) -> None:
    """Ranking by nearness (to the drive, or to the robot at the halt) does no better on the
    gated set than on the set before any gate; the stored baseline is the geometry's."""
    for strategy, before in BEFORE_ANY_GATE.items():
        taus = [getattr(s.baseline, f"{strategy}_tau") for s in shipped.study if s.baseline]
        assert len(taus) == 48 and np.mean(taus) <= before + 1e-9, strategy
    for s in (*shipped.training, *shipped.study):
        recomputed = replace(s, baseline=None).nearness()
        assert s.baseline is not None
        np.testing.assert_allclose(s.baseline.path_distance, recomputed.path_distance)
        assert (s.baseline.path_tau, s.baseline.halt_tau) == (
            recomputed.path_tau,
            recomputed.halt_tau,
        )


def test_the_contact_sheet_opens_with_the_radius_and_nearness_distributions(
    shipped: ScenarioSet,
) -> None:
    import matplotlib.pyplot as plt

    from study.design.sheet import summary_page
    from study.xai.stability import radius_summary

    every = (*shipped.training, *shipped.study)
    radii = [s.stability.radius for s in every if s.stability]
    figure = summary_page(shipped)
    left, right = figure.axes
    bars = {round(p.get_x() + p.get_width() / 2, 2): p.get_height() for p in left.patches}
    assert bars == Counter(radii) and min(bars) >= 2.0
    assert left.get_title().replace("\n", " ") == radius_summary(radii)
    counts = [p.get_height() for p in right.patches]
    assert sum(counts) == 2 * 48  # both strategies' taus of the 48 study scenarios
    means = [np.mean([getattr(s.baseline, f"{k}_tau") for s in shipped.study]) for k in STRATEGIES]
    assert f"mean path {means[0]:.3f}, halt {means[1]:.3f}" in right.get_title()
    plt.close(figure)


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
