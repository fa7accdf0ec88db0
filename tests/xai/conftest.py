"""Actors for the attribution tests: a seeded random one always, the shipped one when present."""

from __future__ import annotations

import numpy as np
import pytest

from study.policy.network import ActorNetwork, load_policy, random_actor


@pytest.fixture(params=["random", "shipped"])
def actor(request: pytest.FixtureRequest) -> ActorNetwork:
    """Each test runs on the seeded random actor and on the shipped policy's actor."""
    if request.param == "random":
        return random_actor()
    return load_policy().actor


def random_states(n: int, seed: int = 1) -> np.ndarray:
    """States in the observation space: lidar in [0, 1], goal distance [0, 1], bearing [-1, 1]."""
    rng = np.random.default_rng(seed)
    states = rng.uniform(0.0, 1.0, (n, 17)).astype(np.float32)
    states[:, 16] = rng.uniform(-1.0, 1.0, n)
    return states
