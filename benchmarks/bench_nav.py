"""Benchmarks of the navigation world's hot path: one lidar scan and one env step.

Run: ``make bench`` (or ``.venv/bin/python -m pytest benchmarks/bench_nav.py
--benchmark-enable --benchmark-only``). Results are written down in
``benchmarks/README.md``.
"""

from __future__ import annotations

import numpy as np
import pytest

from study.nav import NavEnv, World
from study.nav.worlds import random_scene
from study.protocol import default_nav_settings


@pytest.fixture(scope="module")
def five_obstacle_env() -> NavEnv:
    scene = random_scene(np.random.default_rng(1), n_obstacles=5)
    env = NavEnv(scene=scene, settings=default_nav_settings())
    env.reset(seed=0)
    return env


def test_lidar_scan_360_rays_5_obstacles(benchmark, five_obstacle_env: NavEnv) -> None:
    world: World = five_obstacle_env.world  # type: ignore[assignment]
    pose = five_obstacle_env.pose
    scan = benchmark(world.scan, pose)
    assert scan.distances.shape == (360,)


def test_env_step_5_obstacles(benchmark, five_obstacle_env: NavEnv) -> None:
    env = five_obstacle_env
    start = env.world.scene.start  # type: ignore[union-attr]
    action = np.array([0.2, 0.1], dtype=np.float32)

    def step_from_start() -> None:
        env.pose, env.steps = start, 0
        env.step(action)

    benchmark(step_from_start)
