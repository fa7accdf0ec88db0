"""Live cost of the three attribution methods, side by side with captum in one run.

Run as a script for the table in ``benchmarks/README.md``::

    nice -n 10 .venv/bin/python benchmarks/bench_xai_methods.py [--repeats 3000] [--batch-repeats 6]

For each method (the protocol's default settings: SmoothGrad 16 samples,
Integrated Gradients 16 Gauss-Legendre steps from the free-space baseline):

- ``Explainer.explain``, one state end to end (the server's batch of one:
  action, raw g, the method's g*, object importance from a 360-ray scan);
- ``Explainer.explain_batch``, 10k states end to end;
- captum on the same actor: ``Saliency``, ``NoiseTunnel(Saliency)``
  (smoothgrad) and ``IntegratedGradients`` (gausslegendre), the attribution
  alone (no mapping), torch threads 1 for one state and 2 for 10k.

Cases run interleaved in rounds, so a load spike hits all of them alike.
"""

from __future__ import annotations

import argparse
import os
import platform
from collections.abc import Callable

import numpy as np
import torch
from bench_xai import BATCH, Case, interleaved_samples, load_actor, make_inputs, summary
from captum.attr import IntegratedGradients, NoiseTunnel, Saliency

from study.policy.network import DEFAULT_POLICY_DIR
from study.protocol import AttributionSettings
from study.xai import Explainer
from study.xai.attribution import ig_baseline

SETTINGS = {
    "vanilla_gradient": AttributionSettings(),
    "smoothgrad": AttributionSettings(method="smoothgrad"),
    "integrated_gradients": AttributionSettings(method="integrated_gradients"),
}


def captum_call(actor: torch.nn.Module, method: str, x: torch.Tensor) -> Callable[[], object]:
    """captum's attribution of output 0 of ``actor.pre_activation`` for the states ``x``."""
    forward = actor.pre_activation  # type: ignore[attr-defined]
    settings = SETTINGS[method]
    if method == "vanilla_gradient":
        saliency = Saliency(forward)
        return lambda: saliency.attribute(x.clone().requires_grad_(True), target=0, abs=False)
    if method == "smoothgrad":
        tunnel = NoiseTunnel(Saliency(forward))
        return lambda: tunnel.attribute(
            x.clone(),
            nt_type="smoothgrad",
            nt_samples=settings.samples,
            stdevs=settings.noise_sd,
            target=0,
            abs=False,
        )
    integrated = IntegratedGradients(forward)
    base = torch.from_numpy(ig_baseline(x.numpy(), settings.baseline, 15))
    return lambda: integrated.attribute(
        x.clone(), baselines=base, target=0, n_steps=settings.steps, method="gausslegendre"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3000, help="single-state calls per case")
    parser.add_argument("--batch-repeats", type=int, default=6, help="10k batches per case")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    args = parser.parse_args()
    actor, actor_name = load_actor(DEFAULT_POLICY_DIR)
    inputs = make_inputs()
    state, distances, hits = inputs.states[0], inputs.distances[0], inputs.hit_index[0]
    one = torch.from_numpy(inputs.states[:1].copy())
    batch = torch.from_numpy(inputs.states.copy())
    single, many = args.repeats // args.rounds, max(args.batch_repeats // args.rounds, 1)
    cases: list[Case] = []
    for method, settings in SETTINGS.items():
        explainer = Explainer(actor, attribution=settings)
        cases += [
            (f"{method}: Explainer.explain, 1 state", 1, single, 1,
             lambda e=explainer: e.explain(state, distances, hits, 5)),
            (f"{method}: captum, 1 state", 1, single, 1, captum_call(actor, method, one)),
            (f"{method}: Explainer.explain_batch, 10k states", BATCH, many, 2,
             lambda e=explainer: e.explain_batch(
                 inputs.states, inputs.distances, inputs.hit_index, 5)),
            (f"{method}: captum, 10k states", BATCH, many, 2, captum_call(actor, method, batch)),
        ]  # fmt: skip
    samples = interleaved_samples(cases, args.rounds)
    print(
        f"actor: {actor_name}; machine: {platform.machine()}, {os.cpu_count()} cores, load "
        f"{os.getloadavg()[0]:.1f}; torch {torch.__version__}, numpy {np.__version__}"
    )
    print("| path | median | p99 | states/s |")
    print("| --- | --- | --- | --- |")
    for name, states, *_ in cases:
        median, p99, rate = summary(samples[name], states)
        print(f"| {name} | {median:.4f} ms | {p99:.4f} ms | {rate:,.0f} |")


if __name__ == "__main__":
    main()
