"""The attribution pipeline against finite differences, captum and hand-built scans."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from captum.attr import Saliency
from scipy.stats import kendalltau

from study.nav import NO_HIT, World, random_scene
from study.nav.sensing import sector_ray_index
from study.policy.network import ActorNetwork, random_actor
from study.protocol import default_nav_settings
from study.xai import (
    AttributionError,
    ground_truth,
    object_importance,
    postprocess,
    vanilla_gradient,
)
from study.xai.attribution import MAPPING_CHUNK, MAPPING_MODES
from tests.xai.conftest import random_states

LIMITS = default_nav_settings().action


def velocity_outputs(actions: torch.Tensor) -> torch.Tensor:
    """(v, omega) in physical units from network actions (docs/navigation.md)."""
    v = LIMITS.v_min + (actions[:, 0] + 1) / 2 * (LIMITS.v_max - LIMITS.v_min)
    omega = LIMITS.omega_min + (actions[:, 1] + 1) / 2 * (LIMITS.omega_max - LIMITS.omega_min)
    return torch.stack([v, omega], dim=1)


# --- vanilla_gradient ----------------------------------------------------------------------


@pytest.mark.parametrize("output", ["pre_tanh", "tanh", "velocity"])
def test_gradient_matches_central_finite_differences(actor: ActorNetwork, output: str) -> None:
    # Reference: central differences on a float64 copy of the actor, step 1e-6.
    double = copy.deepcopy(actor).double()
    functions = {
        "pre_tanh": lambda s: double.pre_activation(s)[:, 0],
        "tanh": lambda s: double(s)[:, 0],
        "velocity": lambda s: velocity_outputs(double(s))[:, 0],
    }
    explained = functions[output]
    states = random_states(20)
    step = 1e-6
    base = torch.from_numpy(states.astype(np.float64))
    numeric = np.empty(states.shape)
    with torch.no_grad():
        for j in range(17):
            offset = torch.zeros(17, dtype=torch.float64)
            offset[j] = step
            difference = explained(base + offset) - explained(base - offset)
            numeric[:, j] = (difference / (2 * step)).numpy()
    analytic = vanilla_gradient(actor, states, output=output)  # type: ignore[arg-type]
    scale = np.abs(numeric).max()
    np.testing.assert_allclose(analytic, numeric, rtol=1e-3, atol=1e-4 * scale)


@pytest.mark.parametrize("output", ["pre_tanh", "tanh", "velocity"])
def test_gradient_matches_captum_saliency(actor: ActorNetwork, output: str) -> None:
    # Reference: captum.attr.Saliency with abs=False is the plain input gradient of output 0.
    forward = {
        "pre_tanh": actor.pre_activation,
        "tanh": actor,
        "velocity": lambda s: velocity_outputs(actor(s)),
    }[output]
    states = random_states(64, seed=2)
    inputs = torch.from_numpy(states).requires_grad_(True)
    expected = Saliency(forward).attribute(inputs, target=0, abs=False).detach().numpy()
    result = vanilla_gradient(actor, states, output=output)  # type: ignore[arg-type]
    np.testing.assert_allclose(result, expected, rtol=1e-5, atol=1e-7)


def test_gradient_of_one_state_is_the_batch_row() -> None:
    actor = random_actor()
    states = random_states(5)
    batch = vanilla_gradient(actor, states, output="velocity")
    single = vanilla_gradient(actor, states[3], output="velocity")
    assert single.shape == (17,) and batch.shape == (5, 17)
    np.testing.assert_allclose(single, batch[3], rtol=1e-5, atol=1e-8)  # float32 kernels differ


def test_normalised_map_is_the_same_for_every_output_where_not_saturated(
    actor: ActorNetwork,
) -> None:
    states = random_states(200, seed=3)
    with torch.no_grad():
        z = actor.pre_activation(torch.from_numpy(states))[:, 0].numpy()
    unsaturated = np.abs(z) < 3.0  # 1 - tanh(z)^2 > 0.01
    assert unsaturated.sum() >= 10
    maps = [
        postprocess(vanilla_gradient(actor, states[unsaturated], output=o)[:, :15])[0]
        for o in ("pre_tanh", "tanh", "velocity")
    ]
    np.testing.assert_allclose(maps[1], maps[0], atol=2e-5)
    np.testing.assert_allclose(maps[2], maps[0], atol=2e-5)


def test_saturated_tanh_gives_no_map_but_pre_tanh_still_does() -> None:
    # Why g* differentiates z_v: a float32 tanh saturates to an exactly zero gradient.
    actor = random_actor()
    with torch.no_grad():
        actor.mu[-2].bias[0] = 50.0
    state = random_states(1)[0]
    tanh_map, tanh_degenerate = postprocess(vanilla_gradient(actor, state, output="tanh")[:15])
    z_map, z_degenerate = postprocess(vanilla_gradient(actor, state)[:15])
    assert tanh_degenerate and not tanh_map.any()
    assert not z_degenerate and z_map.max() == 1.0


def test_vanilla_gradient_rejects_bad_input() -> None:
    actor = random_actor()
    with pytest.raises(AttributionError, match="shape"):
        vanilla_gradient(actor, np.zeros(15))
    with pytest.raises(AttributionError, match="output must be one of"):
        vanilla_gradient(actor, np.zeros(17), output="omega")  # type: ignore[arg-type]


# --- postprocess ---------------------------------------------------------------------------


def test_postprocess_follows_eq_2() -> None:
    g = np.array([0.2, -0.6, 0.0, 0.4, -0.1], dtype=np.float32)
    g_star, degenerate = postprocess(g)
    # |g| = .2 .6 0 .4 .1 -> (|g| - 0) / (.6 - 0)
    np.testing.assert_allclose(g_star, [1 / 3, 1.0, 0.0, 2 / 3, 1 / 6], rtol=1e-6)
    assert degenerate is False
    assert g_star.dtype == np.float32
    assert g_star.max() == 1.0 and g_star.min() == 0.0


def test_postprocess_leaves_its_input_alone() -> None:
    for g in (np.array([0.5, -2.0, 1.0], np.float32), np.array([[0.5, -2.0], [1.0, 3.0]])):
        before = g.copy()
        postprocess(g)
        np.testing.assert_array_equal(g, before)


def test_postprocess_degenerate_gives_zeros_and_a_flag_never_nan() -> None:
    for g in (np.full(15, 0.3), np.zeros(15), np.array([0.5, -0.5, 0.5])):
        g_star, degenerate = postprocess(g)
        assert degenerate is True
        np.testing.assert_array_equal(g_star, np.zeros_like(g))
    g_star, degenerate = postprocess(np.array([np.nan, 1.0, 2.0]))
    assert degenerate is True and not np.isnan(g_star).any()


def test_postprocess_batch_is_per_state() -> None:
    batch = np.array([[1.0, 2.0, 3.0], [-4.0, 4.0, 4.0], [0.0, 0.0, 5.0], [1.0, np.inf, 2.0]])
    g_star, degenerate = postprocess(batch)
    assert g_star.shape == batch.shape
    np.testing.assert_array_equal(degenerate, [False, True, False, True])
    for row, flag, expected in zip(g_star, degenerate, batch, strict=True):
        single, single_flag = postprocess(expected)
        np.testing.assert_array_equal(row, single)
        assert flag == single_flag
    assert np.isfinite(g_star).all()


# --- object_importance: hand-built scans ---------------------------------------------------

RAYS, SECTORS = 360, 15
RANGE = 6.0


def empty_scan() -> tuple[np.ndarray, np.ndarray]:
    return np.full(RAYS, RANGE), np.full(RAYS, NO_HIT, dtype=np.int64)


def paint(distances: np.ndarray, hits: np.ndarray, rays: range | list[int], d: float, obj: int):
    index = np.asarray(list(rays)) % RAYS
    distances[index] = d
    hits[index] = obj


def scores(*pairs: tuple[int, float]) -> np.ndarray:
    g_star = np.zeros(SECTORS, dtype=np.float32)
    for sector, value in pairs:
        g_star[sector] = value
    return g_star


def test_object_hit_by_two_sectors_keeps_the_maximum() -> None:
    distances, hits = empty_scan()
    paint(distances, hits, range(5, 40), 1.5, 0)  # spans sector 0 (rays -12..11) and 1 (12..35)
    g_star = scores((0, 0.3), (1, 0.8), (2, 0.5))
    importance = object_importance(g_star, distances, hits, 2)
    np.testing.assert_array_equal(importance, np.array([0.8, 0.0], np.float32))


def test_occluded_object_gets_zero_in_argmin_mode_but_not_in_sector_mode() -> None:
    distances, hits = empty_scan()
    paint(distances, hits, range(-3, 4), 1.0, 0)  # near object straight ahead
    paint(distances, hits, range(4, 10), 3.0, 1)  # farther object, same sector, never the minimum
    g_star = scores((0, 0.75))
    np.testing.assert_array_equal(object_importance(g_star, distances, hits, 3), [0.75, 0.0, 0.0])
    np.testing.assert_array_equal(
        object_importance(g_star, distances, hits, 3, mode="sector"), [0.75, 0.75, 0.0]
    )


def test_argmin_ties_go_to_the_ray_nearest_the_sector_centre() -> None:
    distances, hits = empty_scan()
    paint(distances, hits, [3], 2.0, 0)  # offset +3 from sector 0's centre (ray 0)
    paint(distances, hits, [-2], 2.0, 1)  # offset -2: nearer the centre, wins the tie
    paint(distances, hits, [24 + 4], 2.5, 2)  # sector 1 (centre ray 24): offset +4
    paint(distances, hits, [24 - 4], 2.5, 3)  # offset -4: equally near, the clockwise ray wins
    g_star = scores((0, 0.9), (1, 0.4))
    np.testing.assert_array_equal(
        object_importance(g_star, distances, hits, 4), np.array([0.0, 0.9, 0.0, 0.4], np.float32)
    )


def test_sector_mode_carries_each_sector_score_to_every_object_it_hits() -> None:
    distances, hits = empty_scan()
    paint(distances, hits, range(-12, -6), 1.0, 0)  # sector 0 only
    paint(distances, hits, range(0, 14), 2.0, 1)  # sectors 0 and 1
    paint(distances, hits, range(30, 36), 4.0, 2)  # sector 1 only, behind object 1's rays 12-13
    g_star = scores((0, 0.2), (1, 0.6))
    np.testing.assert_array_equal(
        object_importance(g_star, distances, hits, 4, mode="sector"),
        np.array([0.2, 0.6, 0.6, 0.0], np.float32),
    )
    np.testing.assert_array_equal(
        object_importance(g_star, distances, hits, 4), np.array([0.2, 0.6, 0.0, 0.0], np.float32)
    )


def test_nothing_hit_gives_zeros() -> None:
    distances, hits = empty_scan()
    importance = object_importance(np.ones(SECTORS), distances, hits, 5)
    np.testing.assert_array_equal(importance, np.zeros(5))


def reference_importance(g_star, distances, hits, n_objects, mode):
    """The paper's Eq. 1-2 written out as loops, independent of the vectorised implementation."""
    importance = [0.0] * n_objects
    width = RAYS // SECTORS
    for k in range(SECTORS):
        rays = [(k * width + offset) % RAYS for offset in range(-width // 2, width // 2)]
        if mode == "argmin":
            nearest_centre_first = sorted(
                range(width), key=lambda i: (abs(i - width // 2), i - width // 2)
            )
            best = min(nearest_centre_first, key=lambda i: distances[rays[i]])
            rays = [rays[best]]
        for ray in rays:
            if hits[ray] != NO_HIT:
                importance[hits[ray]] = max(importance[hits[ray]], float(g_star[k]))
    return importance


@pytest.mark.parametrize("mode", ["argmin", "sector"])
def test_importance_in_random_worlds_matches_the_spec_written_as_loops(mode: str) -> None:
    rng = np.random.default_rng(4)
    states = []
    for seed in range(12):
        scene = random_scene(np.random.default_rng(seed), n_obstacles=5)
        scan = World(scene, default_nav_settings()).scan(scene.start)
        g_star = rng.uniform(0, 1, SECTORS).astype(np.float32)
        expected = reference_importance(g_star, scan.distances, scan.hit_index, 5, mode)
        result = object_importance(g_star, scan.distances, scan.hit_index, 5, mode=mode)  # type: ignore[arg-type]
        np.testing.assert_allclose(result, expected)
        states.append((g_star, scan.distances, scan.hit_index, expected))
    batch = object_importance(
        np.stack([s[0] for s in states]),
        np.stack([s[1] for s in states]),
        np.stack([s[2] for s in states]),
        5,
        mode=mode,  # type: ignore[arg-type]
    )
    np.testing.assert_allclose(batch, [s[3] for s in states])


def test_batches_larger_than_a_mapping_chunk_equal_the_per_state_mapping() -> None:
    rng = np.random.default_rng(7)
    worlds = [
        World(random_scene(np.random.default_rng(s), n_obstacles=5), default_nav_settings())
        for s in range(10)
    ]
    scans = [world.scan(world.scene.start) for world in worlds]
    picks = rng.integers(0, 10, MAPPING_CHUNK * 2 + 5)
    distances = np.stack([scans[i].distances for i in picks])
    hits = np.stack([scans[i].hit_index for i in picks])
    g_star = rng.uniform(0, 1, (len(picks), SECTORS)).astype(np.float32)
    for mode in MAPPING_MODES:
        batch = object_importance(g_star, distances, hits, 5, mode=mode)
        rows = [
            object_importance(g, d, h, 5, mode=mode)
            for g, d, h in zip(g_star, distances, hits, strict=True)
        ]
        np.testing.assert_array_equal(batch, np.stack(rows))


def test_object_importance_rejects_bad_input() -> None:
    distances, hits = empty_scan()
    g_star = np.zeros(SECTORS)
    with pytest.raises(AttributionError, match="mode must be one of"):
        object_importance(g_star, distances, hits, 2, mode="nearest")  # type: ignore[arg-type]
    with pytest.raises(AttributionError, match="one shape"):
        object_importance(g_star, distances, hits[:-1], 2)
    with pytest.raises(AttributionError, match="do not divide"):
        object_importance(g_star, distances[:-1], hits[:-1], 2)
    with pytest.raises(AttributionError, match="batch shape"):
        object_importance(np.zeros((2, SECTORS)), distances, hits, 2)
    hits[7] = 2
    with pytest.raises(AttributionError, match=r"\[-1, 1\] for 2 objects"):
        object_importance(g_star, distances, hits, 2)
    with pytest.raises(AttributionError, match="integers"):
        object_importance(g_star, distances, hits.astype(float), 3)


def test_sector_index_is_the_one_sensing_uses() -> None:
    # The sector mode's ray sets are study.nav.sensing's: sector 0 centred on the heading.
    index = sector_ray_index(RAYS, SECTORS)
    assert index[0, 12] == 0 and index[0, 0] == 348 and index[1, 0] == 12


# --- ground_truth --------------------------------------------------------------------------

IDS = ("o1", "o2", "o3", "o4", "o5")


def test_ground_truth_ranks_most_important_first_with_explicit_ties() -> None:
    truth = ground_truth([0.0, 0.9, 0.0, 0.4, 0.9], IDS)
    assert truth.ranking == ("o2", "o5", "o4", "o1", "o3")
    assert truth.ranks == (4.5, 1.5, 4.5, 3.0, 1.5)
    assert truth.tied_groups == (("o2", "o5"), ("o1", "o3"))
    assert not truth.constant
    assert truth.rank_of("o4") == 3.0


def test_ground_truth_ranks_give_kendall_tau_b_with_agreement_positive() -> None:
    # Reference: scipy.stats.kendalltau (tau-b) on the raw importance, sign flipped so
    # that rank 1 = most important agrees with large importance.
    importance = np.array([0.1, 0.9, 0.0, 0.4, 0.0])
    truth = ground_truth(importance, IDS)
    perfect = [3, 1, 4, 2, 5]
    assert kendalltau(truth.ranks, perfect).statistic == pytest.approx(
        kendalltau(-importance, perfect).statistic
    )
    assert 0.9 < kendalltau(truth.ranks, perfect).statistic < 1.0  # a tie caps tau-b below 1
    untied = ground_truth([0.1, 0.9, 0.2, 0.4, 0.0], IDS)
    assert kendalltau(untied.ranks, [4, 1, 3, 2, 5]).statistic == pytest.approx(1.0)
    assert kendalltau(untied.ranks, [2, 5, 3, 4, 1]).statistic == pytest.approx(-1.0)


def test_constant_ground_truth_is_flagged_and_has_no_tau() -> None:
    truth = ground_truth(np.zeros(5), IDS)
    assert truth.constant and truth.tied_groups == (IDS,)
    assert truth.ranks == (3.0,) * 5
    assert np.isnan(kendalltau(truth.ranks, [1, 2, 3, 4, 5]).statistic)


def test_ground_truth_rejects_bad_input() -> None:
    with pytest.raises(AttributionError, match="one value per object"):
        ground_truth([0.1, 0.2], IDS)
    with pytest.raises(AttributionError, match="unique"):
        ground_truth([0.1, 0.2], ["o1", "o1"])
    with pytest.raises(AttributionError, match="finite"):
        ground_truth([0.1, np.nan], ["o1", "o2"])


@pytest.mark.subprocess
def test_package_names_load_lazily_and_cli_imports_stay_light():
    import subprocess
    import sys

    import study.xai

    assert set(study.xai.__all__) == set(study.xai._SOURCES)
    assert study.xai.Explainer.__name__ == "Explainer"
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = study.xai.nothing  # type: ignore[attr-defined]
    # building the xvr parser must not import torch (every command paid ~3 s for it)
    probe = "import sys, study.cli; study.cli.build_parser(); print('torch' in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False"
