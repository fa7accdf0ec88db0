"""The fast live path against torch autograd, the actor's forward pass and the pure functions."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from torch import nn

from study.nav import World, random_scene
from study.nav.kinematics import to_velocity
from study.policy.network import ActorNetwork, random_actor
from study.protocol import default_nav_settings
from study.xai import (
    AttributionError,
    Explainer,
    object_importance,
    postprocess,
    vanilla_gradient,
)
from study.xai.live import BATCH_CHUNK
from tests.xai.conftest import random_states


def test_analytic_gradient_equals_torch_autograd(actor: ActorNetwork) -> None:
    # Reference: torch autograd (vanilla_gradient, itself checked against captum and
    # finite differences) on the same float32 weights. Summation order differs, so small
    # entries of a gradient carry float32 rounding of its largest ones: atol scales with it.
    explainer = Explainer(actor)
    states = random_states(500, seed=5)
    expected = vanilla_gradient(actor, states)
    scale = np.abs(expected).max(axis=1, keepdims=True)
    difference = np.abs(explainer.pre_tanh_gradient(states) - expected)
    assert np.all(difference <= 1e-5 * np.abs(expected) + 1e-6 * scale)
    for state, row_expected, row_scale in zip(states[:20], expected, scale, strict=False):
        difference = np.abs(explainer.pre_tanh_gradient(state) - row_expected)
        assert np.all(difference <= 1e-5 * np.abs(row_expected) + 1e-6 * row_scale)


def test_batches_larger_than_a_chunk_are_explained_whole() -> None:
    actor = random_actor()
    states = random_states(BATCH_CHUNK * 2 + 37, seed=6)
    np.testing.assert_allclose(
        Explainer(actor).pre_tanh_gradient(states),
        vanilla_gradient(actor, states),
        rtol=1e-5,
        atol=1e-7,
    )


def float64_velocity_gradient(actor: ActorNetwork, state: np.ndarray) -> np.ndarray:
    """d v / d s on a float64 copy of the actor: autograd of z_v times dv/dz = dv/da / cosh^2 z_v.

    (Autograd through tanh computes 1 - tanh^2, which is exactly 0 past |z_v| = 19 even in
    float64; 1 / cosh^2 has no cancellation.)
    """
    double = copy.deepcopy(actor).double()
    limits = default_nav_settings().action
    x = torch.from_numpy(state.astype(np.float64)).requires_grad_(True)
    z_v = double.pre_activation(x[None])[0, 0]
    (gradient,) = torch.autograd.grad(z_v, x)
    dv_dz = (limits.v_max - limits.v_min) / 2 / np.cosh(z_v.item()) ** 2
    return gradient.numpy() * dv_dz


def test_explain_matches_the_reference_pipeline(actor: ActorNetwork) -> None:
    explainer = Explainer(actor)
    limits = default_nav_settings().action
    for seed in range(8):
        scene = random_scene(np.random.default_rng(seed), n_obstacles=5)
        world = World(scene, default_nav_settings())
        scan = world.scan(scene.start)
        state = world.state(scene.start, scan)
        step = explainer.explain(state, scan.distances, scan.hit_index, 5)
        with torch.no_grad():
            action = actor(torch.from_numpy(state[None]))[0].numpy()
        np.testing.assert_allclose(step.action, action, rtol=1e-5, atol=1e-6)
        assert step.velocity == pytest.approx(to_velocity(action, limits), abs=1e-6)
        # Raw g against float64 autograd: near tanh saturation float32's 1 - a^2 loses digits,
        # which the live path avoids by taking tanh' from z in float64.
        g = float64_velocity_gradient(actor, state)
        np.testing.assert_allclose(step.g, g, rtol=1e-4, atol=1e-5 * np.abs(g).max())
        g_star, degenerate = postprocess(vanilla_gradient(actor, state)[:15])
        np.testing.assert_allclose(step.g_star, g_star, atol=1e-5)
        assert step.degenerate == degenerate
        np.testing.assert_allclose(
            step.importance,
            object_importance(g_star, scan.distances, scan.hit_index, 5),
            atol=1e-5,
        )
        assert step.g.dtype == step.g_star.dtype == step.importance.dtype == np.float32


@pytest.mark.parametrize("mode", ["argmin", "sector"])
def test_explain_batch_equals_explain_per_state(mode: str) -> None:
    explainer = Explainer(random_actor())
    scenes = [random_scene(np.random.default_rng(seed), n_obstacles=5) for seed in range(6)]
    worlds = [World(scene, default_nav_settings()) for scene in scenes]
    scans = [world.scan(world.scene.start) for world in worlds]
    states = np.stack(
        [world.state(world.scene.start, scan) for world, scan in zip(worlds, scans, strict=True)]
    )
    distances = np.stack([scan.distances for scan in scans])
    hits = np.stack([scan.hit_index for scan in scans])
    batch = explainer.explain_batch(states, distances, hits, 5, mode=mode)  # type: ignore[arg-type]
    assert len(batch) == 6
    for i in range(6):
        step = explainer.explain(states[i], distances[i], hits[i], 5, mode=mode)  # type: ignore[arg-type]
        np.testing.assert_allclose(batch.action[i], step.action, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(batch.velocity[i], step.velocity, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(batch.g[i], step.g, rtol=1e-4, atol=1e-8)
        np.testing.assert_allclose(batch.g_star[i], step.g_star, atol=1e-5)
        np.testing.assert_allclose(batch.importance[i], step.importance, atol=1e-5)
        assert batch.degenerate[i] == step.degenerate


def test_act_is_the_forward_pass() -> None:
    actor = random_actor()
    states = random_states(50)
    with torch.no_grad():
        expected = actor(torch.from_numpy(states)).numpy()
    np.testing.assert_allclose(Explainer(actor).act(states), expected, rtol=1e-5, atol=1e-6)


def test_explainer_keeps_the_weights_it_was_built_with() -> None:
    actor = random_actor()
    explainer = Explainer(actor)
    state = random_states(1)[0]
    before = explainer.pre_tanh_gradient(state)
    with torch.no_grad():
        actor.mu[0].weight.mul_(2.0)
    np.testing.assert_array_equal(explainer.pre_tanh_gradient(state), before)


def test_explainer_rejects_actors_and_states_it_cannot_explain() -> None:
    with pytest.raises(AttributionError, match="Linear and ReLU"):
        Explainer(nn.Sequential(nn.Linear(17, 8), nn.Tanh(), nn.Linear(8, 2), nn.Tanh()))
    with pytest.raises(AttributionError, match="the protocol needs 17"):
        Explainer(ActorNetwork(12, 2, (8,)))
    explainer = Explainer(random_actor())
    distances, hits = np.full(360, 6.0), np.full(360, -1)
    with pytest.raises(AttributionError, match=r"shape \(17,\)"):
        explainer.explain(np.zeros(15), distances, hits, 5)
    with pytest.raises(AttributionError, match=r"shape \(N, 17\)"):
        explainer.explain_batch(np.zeros(17), distances, hits, 5)


def test_an_empty_batch_gives_empty_results() -> None:
    explainer = Explainer(random_actor())
    for mode in ("argmin", "sector"):
        batch = explainer.explain_batch(
            np.zeros((0, 17)), np.zeros((0, 360)), np.zeros((0, 360), dtype=int), 5, mode=mode
        )  # type: ignore[arg-type]
        assert len(batch) == 0 and batch.importance.shape == (0, 5) and batch.g.shape == (0, 17)


def test_raw_gradient_stays_nonzero_where_one_minus_tanh_squared_underflows() -> None:
    # z_v near 30: 1 - tanh(z)^2 is exactly 0 in float64, the true tanh' = 1/cosh^2 z is 3.5e-26.
    actor = random_actor()
    with torch.no_grad():
        actor.mu[-2].bias[0] = 30.0
    explainer = Explainer(actor)
    states = random_states(6, seed=9)
    dz_ds = vanilla_gradient(actor, states).astype(np.float64)
    with torch.no_grad():
        z_v = actor.pre_activation(torch.from_numpy(states))[:, 0].double().numpy()
    assert np.all(z_v > 20) and np.all(1 - np.tanh(z_v) ** 2 == 0)
    limits = default_nav_settings().action
    expected = dz_ds * ((limits.v_max - limits.v_min) / 2 / np.cosh(z_v) ** 2)[:, None]
    batch = explainer.explain_batch(states, np.full((6, 360), 6.0), np.full((6, 360), -1), 5)
    for i, state in enumerate(states):
        step = explainer.explain(state, np.full(360, 6.0), np.full(360, -1), 5)
        assert np.count_nonzero(step.g) == np.count_nonzero(dz_ds[i])
        np.testing.assert_allclose(step.g, expected[i], rtol=1e-4)
        np.testing.assert_allclose(batch.g[i], expected[i], rtol=1e-4)


def test_sech_squared_equals_one_over_cosh_squared() -> None:
    from study.xai.attribution import sech_squared

    z = np.array([-400.0, -40.0, -19.5, -3.0, 0.0, 1e-9, 2.5, 19.5, 40.0, 300.0])
    np.testing.assert_allclose(sech_squared(z), 1 / np.cosh(z) ** 2, rtol=1e-13)
    assert [sech_squared(float(v)) for v in z] == pytest.approx(
        list(1 / np.cosh(z) ** 2), rel=1e-13
    )
