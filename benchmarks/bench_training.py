"""Training throughput: SB3's defaults against the shipped configuration.

Both variants train TD3 (net_arch [256, 128, 64]) for the same number of
environment steps past ``learning_starts`` on the shipped training worlds, so
the figure is the steady-state rate of a long run (validation excluded):

- ``sb3_defaults``: one env, one gradient step of batch 256 per env step.
- ``shipped``: ``study/policy/td3.yaml`` as is (vectorised envs, its
  train_freq / gradient_steps ratio and batch size).

Run: ``.venv/bin/python -m pytest benchmarks/bench_training.py --benchmark-enable
--benchmark-only`` (about a minute); results in ``benchmarks/README.md``. The
full run's own wall time and steps/s are in ``data/policy/policy.json``.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from study.policy.config import TrainingConfig, load_training_config
from study.policy.training import build_model, make_training_env

STEPS = 6000
"""Environment steps measured after the (untimed) warm-up to learning_starts."""


def sb3_defaults(config: TrainingConfig) -> TrainingConfig:
    td3 = dataclasses.replace(config.td3, train_freq=1, gradient_steps=1, batch_size=256, n_steps=1)
    return dataclasses.replace(config, n_envs=1, td3=td3)


@pytest.mark.parametrize("variant", ["sb3_defaults", "shipped"])
def test_training_steps_per_second(benchmark, variant: str, bench_smoke: bool) -> None:
    config = load_training_config()
    if variant == "sb3_defaults":
        config = sb3_defaults(config)
    warmup, steps = (200, 50) if bench_smoke else (2000, STEPS)
    config = dataclasses.replace(
        config, td3=dataclasses.replace(config.td3, learning_starts=warmup)
    )
    torch.set_num_threads(config.torch_threads)
    env = make_training_env(config)
    model = build_model(config, env)
    model.learn(total_timesteps=warmup)

    def measured_segment() -> None:
        model.learn(total_timesteps=steps, reset_num_timesteps=False)

    benchmark.pedantic(measured_segment, rounds=1, iterations=1)
    if benchmark.stats is not None:  # None under --benchmark-disable: nothing was timed
        seconds = benchmark.stats.stats.mean
        benchmark.extra_info["steps_per_s"] = steps / seconds
        benchmark.extra_info["full_run_minutes"] = config.total_timesteps / (steps / seconds) / 60
    env.close()
    assert model.num_timesteps >= warmup + steps
