"""Shared fixtures: a tiny training configuration that runs in seconds."""

from __future__ import annotations

import dataclasses

import pytest

from study.policy.config import TrainingConfig, load_training_config


def tiny_config(timesteps: int, *, learning_starts: int = 100) -> TrainingConfig:
    """The shipped configuration shrunk to a few seconds of training and validation."""
    config = load_training_config()
    return dataclasses.replace(
        config,
        total_timesteps=timesteps,
        n_envs=2,
        td3=dataclasses.replace(
            config.td3, learning_starts=learning_starts, buffer_size=10_000, batch_size=64
        ),
        evaluation=dataclasses.replace(
            config.evaluation,
            every_steps=max(timesteps // 2, 1),
            validation_episodes=3,
            test_episodes=4,
        ),
        max_episode_steps=60,
    )


@pytest.fixture
def tiny() -> TrainingConfig:
    return tiny_config(400)
