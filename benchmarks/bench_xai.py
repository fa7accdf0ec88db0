"""Benchmarks of the live explanation path, side by side with captum's Saliency on the same actor.

Run as a script for the table in ``benchmarks/README.md`` (median, p99,
states/s and the speed-up, all in one process)::

    nice -n 10 .venv/bin/python benchmarks/bench_xai.py [--policy data/policy] [--repeats 20000]

or through pytest-benchmark::

    .venv/bin/python -m pytest benchmarks/bench_xai.py --benchmark-enable --benchmark-only

"One state end to end" is :meth:`study.xai.Explainer.explain`: action,
raw g, g* and object importance from a state and its 360-ray scan. captum's
call is ``Saliency(actor.pre_activation).attribute(x, target=0, abs=False)``:
the gradient alone, so the comparison favours captum.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from captum.attr import Saliency

from study.errors import PolicyError
from study.nav import World, random_scene
from study.policy.network import DEFAULT_POLICY_DIR, ActorNetwork, load_policy, random_actor
from study.protocol import default_nav_settings
from study.xai import Explainer

BATCH = 10_000
SCENES = 200


@dataclass(frozen=True)
class Inputs:
    """States and scans of 5-obstacle random worlds at their start poses, tiled to BATCH."""

    states: np.ndarray
    distances: np.ndarray
    hit_index: np.ndarray


def make_inputs(seed: int = 0) -> Inputs:
    worlds = [
        World(random_scene(np.random.default_rng([seed, i]), n_obstacles=5), default_nav_settings())
        for i in range(SCENES)
    ]
    scans = [world.scan(world.scene.start) for world in worlds]
    states = np.stack([w.state(w.scene.start, s) for w, s in zip(worlds, scans, strict=True)])
    repeat = -(-BATCH // SCENES)
    return Inputs(
        states=np.tile(states, (repeat, 1))[:BATCH],
        distances=np.tile(np.stack([s.distances for s in scans]), (repeat, 1))[:BATCH],
        hit_index=np.tile(np.stack([s.hit_index for s in scans]), (repeat, 1))[:BATCH],
    )


def load_actor(folder: Path) -> tuple[ActorNetwork, str]:
    """The shipped actor, or a seeded random one of the same shape if none is shipped yet."""
    try:
        loaded = load_policy(folder)
        return loaded.actor, f"shipped policy {loaded.content_hash[:19]}"
    except PolicyError:
        return random_actor(0), "seeded random actor (no policy shipped)"


def captum_saliency(actor: ActorNetwork) -> Callable[[torch.Tensor], torch.Tensor]:
    saliency = Saliency(actor.pre_activation)

    def attribute(x: torch.Tensor) -> torch.Tensor:
        return saliency.attribute(x.requires_grad_(True), target=0, abs=False)

    return attribute


def timings(call: Callable[[], object], repeats: int) -> list[float]:
    for _ in range(min(repeats // 10, 500)):
        call()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        samples.append(time.perf_counter() - start)
    return samples


Case = tuple[str, int, int, int, Callable[[], object]]
"""A benchmark case: name, states per call, calls per round, torch threads, the call."""


def interleaved_samples(cases: list[Case], rounds: int) -> dict[str, list[float]]:
    """Seconds per call of every case, the cases run in turn each round (a load spike hits all)."""
    samples: dict[str, list[float]] = {name: [] for name, *_ in cases}
    for _ in range(rounds):
        for name, _, calls, threads, call in cases:
            torch.set_num_threads(threads)
            samples[name] += timings(call, calls)
    return samples


def summary(samples: list[float], states: int) -> tuple[float, float, float]:
    """Median and p99 in milliseconds, states per second at the median."""
    median = statistics.median(samples)
    p99 = float(np.percentile(samples, 99))
    return median * 1e3, p99 * 1e3, states / median


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, default=DEFAULT_POLICY_DIR)
    parser.add_argument("--repeats", type=int, default=20_000, help="single-state calls timed")
    parser.add_argument("--batch-repeats", type=int, default=30, help="10k-state batches timed")
    parser.add_argument(
        "--rounds", type=int, default=5, help="interleaved rounds (fair under load)"
    )
    args = parser.parse_args()
    actor, actor_name = load_actor(args.policy)
    inputs = make_inputs()
    explainer = Explainer(actor)
    captum = captum_saliency(actor)
    state, distances, hits = inputs.states[0], inputs.distances[0], inputs.hit_index[0]
    one = torch.from_numpy(inputs.states[:1].copy())
    batch = torch.from_numpy(inputs.states.copy())
    single, many = args.repeats // args.rounds, max(args.batch_repeats // args.rounds, 1)
    cases: list[Case] = [
        # name, states per call, calls per round, torch threads, call
        ("captum Saliency, 1 state (torch threads 1)", 1, single, 1, lambda: captum(one.clone())),
        ("captum Saliency, 1 state (torch threads 2)", 1, single, 2, lambda: captum(one.clone())),
        ("Explainer.pre_tanh_gradient, 1 state", 1, single, 1,
         lambda: explainer.pre_tanh_gradient(state)),
        ("Explainer.explain, 1 state end to end", 1, single, 1,
         lambda: explainer.explain(state, distances, hits, 5)),
        ("captum Saliency, 10k states (gradient only)", BATCH, many, 2,
         lambda: captum(batch.clone())),
        ("Explainer.pre_tanh_gradient, 10k states", BATCH, many, 2,
         lambda: explainer.pre_tanh_gradient(inputs.states)),
        ("Explainer.explain_batch, 10k states end to end", BATCH, many, 2,
         lambda: explainer.explain_batch(inputs.states, inputs.distances, inputs.hit_index, 5)),
    ]  # fmt: skip
    samples = interleaved_samples(cases, args.rounds)
    results = {name: summary(samples[name], states) for name, states, *_ in cases}
    print(
        f"actor: {actor_name}; machine: {platform.machine()}, {os.cpu_count()} cores, load "
        f"{os.getloadavg()[0]:.1f}; torch {torch.__version__}, numpy {np.__version__}"
    )
    print("| path | median | p99 | states/s |")
    print("| --- | --- | --- | --- |")
    for name, (median, p99, rate) in results.items():
        print(f"| {name} | {median:.4f} ms | {p99:.4f} ms | {rate:,.0f} |")
    captum_best = min(results[name][0] for name, *_ in cases[:2])
    for name in ("Explainer.explain, 1 state end to end", "Explainer.pre_tanh_gradient, 1 state"):
        print(f"speed-up of {name} over captum's best single call: "
              f"{captum_best / results[name][0]:.1f}x")  # fmt: skip


@pytest.fixture(scope="module")
def setup() -> tuple[Explainer, Callable[[torch.Tensor], torch.Tensor], Inputs]:
    actor, _ = load_actor(DEFAULT_POLICY_DIR)
    return Explainer(actor), captum_saliency(actor), make_inputs()


def test_explain_one_state(benchmark, setup) -> None:
    explainer, _, inputs = setup
    benchmark(explainer.explain, inputs.states[0], inputs.distances[0], inputs.hit_index[0], 5)


def test_captum_saliency_one_state(benchmark, setup) -> None:
    _, captum, inputs = setup
    one = torch.from_numpy(inputs.states[:1].copy())
    benchmark(lambda: captum(one.clone()))


def test_explain_batch_10k(benchmark, setup) -> None:
    explainer, _, inputs = setup
    benchmark(explainer.explain_batch, inputs.states, inputs.distances, inputs.hit_index, 5)


def test_captum_saliency_10k(benchmark, setup) -> None:
    _, captum, inputs = setup
    batch = torch.from_numpy(inputs.states.copy())
    benchmark(lambda: captum(batch.clone()))


if __name__ == "__main__":
    main()
