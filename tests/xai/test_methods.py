"""SmoothGrad and Integrated Gradients: the torch reference against captum, live path against it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from captum.attr import IntegratedGradients, NoiseTunnel, Saliency

from study.errors import ProtocolError
from study.nav import World, random_scene
from study.policy.network import ActorNetwork, random_actor
from study.protocol import (
    DEFAULT_PROTOCOL_PATH,
    AttributionSettings,
    default_nav_settings,
    load_protocol,
)
from study.xai import Explainer, object_importance, postprocess
from study.xai.attribution import ig_baseline, method_attribution, smoothgrad_noise
from tests.xai.conftest import random_states

SMOOTHGRAD = AttributionSettings(method="smoothgrad", noise_sd=0.1, samples=12, seed=3)
INTEGRATED = AttributionSettings(method="integrated_gradients", steps=24)


def test_smoothgrad_equals_captum_noise_tunnel_with_the_same_draws(
    actor: ActorNetwork, monkeypatch: pytest.MonkeyPatch
) -> None:
    states = random_states(9, seed=4)
    noise = smoothgrad_noise(SMOOTHGRAD, 17)
    drawn = []

    def same_draws(mean: float, std: torch.Tensor) -> torch.Tensor:
        # captum repeats each state nt_samples times (repeat_interleave) and adds one draw each.
        assert mean == 0 and torch.allclose(std, torch.tensor(SMOOTHGRAD.noise_sd))
        drawn.append(std.shape)
        return torch.from_numpy(np.tile(noise, (len(states), 1)))

    monkeypatch.setattr(torch, "normal", same_draws)
    tunnel = NoiseTunnel(Saliency(actor.pre_activation))
    expected = tunnel.attribute(
        torch.from_numpy(states),
        nt_type="smoothgrad",
        nt_samples=SMOOTHGRAD.samples,
        stdevs=SMOOTHGRAD.noise_sd,
        target=0,
        abs=False,
    )
    assert drawn == [(9 * 12, 17)]
    reference = method_attribution(actor, states, SMOOTHGRAD)
    np.testing.assert_allclose(reference, expected.detach().numpy(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("baseline", ["free_space", "zeros"])
def test_integrated_gradients_equal_captum(actor: ActorNetwork, baseline: str) -> None:
    settings = AttributionSettings(method="integrated_gradients", steps=24, baseline=baseline)  # type: ignore[arg-type]
    states = random_states(9, seed=5)
    base = ig_baseline(states, settings.baseline, 15)
    expected = IntegratedGradients(actor.pre_activation).attribute(
        torch.from_numpy(states),
        baselines=torch.from_numpy(base),
        target=0,
        n_steps=settings.steps,
        method="gausslegendre",
    )
    reference = method_attribution(actor, states, settings)
    scale = np.abs(reference).max()
    np.testing.assert_allclose(reference, expected.detach().numpy(), rtol=1e-4, atol=1e-6 * scale)
    if baseline == "free_space":
        assert not reference[:, 15:].any()  # the goal entries equal their baseline


@pytest.mark.parametrize("settings", [SMOOTHGRAD, INTEGRATED], ids=["smoothgrad", "ig"])
def test_the_live_path_equals_the_reference(actor: ActorNetwork, settings) -> None:  # type: ignore[no-untyped-def]
    explainer = Explainer(actor, attribution=settings)
    states = random_states(70, seed=6)
    reference = method_attribution(actor, states, settings)
    scale = np.abs(reference).max(axis=1, keepdims=True)
    assert np.all(
        np.abs(explainer.attribute(states) - reference) <= 1e-5 * np.abs(reference) + 2e-6 * scale
    )
    np.testing.assert_allclose(
        explainer.attribute(states[3]), explainer.attribute(states)[3], rtol=1e-5, atol=1e-7
    )


@pytest.mark.parametrize("settings", [SMOOTHGRAD, INTEGRATED], ids=["smoothgrad", "ig"])
def test_explain_maps_the_method_through_eq2_and_keeps_raw_g_vanilla(settings) -> None:  # type: ignore[no-untyped-def]
    actor = random_actor()
    vanilla, method = Explainer(actor), Explainer(actor, attribution=settings)
    scenes = [random_scene(np.random.default_rng(seed), n_obstacles=5) for seed in range(4)]
    rows = []
    for scene in scenes:
        world = World(scene, default_nav_settings())
        scan = world.scan(scene.start)
        state = world.state(scene.start, scan)
        step = method.explain(state, scan.distances, scan.hit_index, 5)
        g_star, _ = postprocess(method_attribution(actor, state, settings)[:15])
        np.testing.assert_allclose(step.g_star, g_star, atol=1e-5)
        np.testing.assert_allclose(
            step.importance, object_importance(g_star, scan.distances, scan.hit_index, 5), atol=1e-5
        )
        plain = vanilla.explain(state, scan.distances, scan.hit_index, 5)
        np.testing.assert_array_equal(step.g, plain.g)
        np.testing.assert_array_equal(step.action, plain.action)
        rows.append((state, scan, step))
    states = np.stack([r[0] for r in rows])
    batch = method.explain_batch(
        states,
        np.stack([r[1].distances for r in rows]),
        np.stack([r[1].hit_index for r in rows]),
        5,
    )
    for i, (_, _, step) in enumerate(rows):
        np.testing.assert_allclose(batch.g_star[i], step.g_star, atol=1e-5)
        np.testing.assert_allclose(batch.importance[i], step.importance, atol=1e-5)


def test_smoothgrad_draws_are_fixed_by_the_seed() -> None:
    a, b = smoothgrad_noise(SMOOTHGRAD, 17), smoothgrad_noise(SMOOTHGRAD, 17)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (12, 17)
    other = smoothgrad_noise(
        AttributionSettings(method="smoothgrad", noise_sd=0.1, samples=12, seed=4), 17
    )
    assert not np.array_equal(a, other)
    assert abs(a.std() - 0.1) < 0.02


def test_the_protocol_holds_the_method_and_refuses_bad_values(tmp_path: Path) -> None:
    assert load_protocol().attribution == AttributionSettings()  # the paper's, section optional
    text = DEFAULT_PROTOCOL_PATH.read_text()
    path = tmp_path / "study.yaml"
    path.write_text(text + "\nattribution: {method: smoothgrad, samples: 32, noise_sd: 0.02}\n")
    assert load_protocol(path).attribution.samples == 32
    path.write_text(text + "\nattribution: {method: smoothgrad, samples: 0}\n")
    with pytest.raises(ProtocolError, match=r"attribution\.samples"):
        load_protocol(path)
    path.write_text(text + "\nattribution: {method: deeplift}\n")
    with pytest.raises(ProtocolError, match=r"attribution\.method"):
        load_protocol(path)
