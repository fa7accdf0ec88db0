"""The Gymnasium env: API checks, determinism, episode ends and fixed scenes."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from study.nav import ENV_ID, NavEnv
from study.nav.geometry import Obstacle, Pose, Scene
from study.nav.worlds import WorldDistribution, random_scene
from study.protocol import default_nav_settings


def rollout(seed: int, steps: int = 200):
    env = NavEnv(settings=default_nav_settings())
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        trace.append(np.append(obs, reward))
        if terminated or truncated:
            obs, _ = env.reset()
            trace.append(obs)
    return np.concatenate(trace)


def test_passes_gymnasium_and_sb3_env_checkers():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # render-mode probing needs a spec
        check_env(NavEnv(settings=default_nav_settings()), skip_render_check=True)
    sb3_check_env(NavEnv(settings=default_nav_settings()), warn=False)


def test_registered_with_gymnasium():
    env = gym.make(ENV_ID, settings=default_nav_settings())
    obs, _ = env.reset(seed=1)
    assert obs.shape == (17,)
    env.close()


def test_two_rollouts_with_one_seed_are_identical_and_other_seeds_differ():
    assert np.array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


def test_observations_stay_inside_the_observation_space():
    env = NavEnv(settings=default_nav_settings())
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        assert env.observation_space.contains(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()


def corridor(goal_x: float, *obstacles: Obstacle) -> Scene:
    return Scene(start=Pose(0.0, 0.0, 0.0), goal=(goal_x, 0.0), obstacles=obstacles)


def test_reaching_the_goal_terminates_with_plus_20():
    env = NavEnv(scene=corridor(1.02), settings=default_nav_settings())
    env.reset(seed=0)
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        if terminated:
            break
    assert terminated and not truncated and info["is_success"]
    assert info["reward_goal"] == 20.0 and reward == pytest.approx(
        20.0 + info["reward_time"] + info["reward_jerk"]
    )
    # 0.05 m per step: d < 0.3 first holds after 15 steps (d = 0.27; after 14 it is 0.32)
    assert info["steps"] == 15


def test_collision_terminates_with_minus_20():
    wall = Obstacle("o1", "shelf", "box", 1.0, 0.0, 0.0, 0.4, 2.0, 1.8)
    env = NavEnv(scene=corridor(3.0, wall), settings=default_nav_settings())
    env.reset(seed=0)
    for _ in range(40):
        _, _, terminated, _, info = env.step(np.array([1.0, 0.0], np.float32))
        if terminated:
            break
    assert info["collision"] and not info["is_success"] and info["reward_collision"] == -20.0
    assert info["reward_proximity"] == -0.001  # it was closer than 0.4 m to the wall
    assert info["pose"].x > 0.8 - 0.25 - 1e-9


def test_step_limit_truncates_with_minus_1():
    env = NavEnv(scene=corridor(5.0), max_episode_steps=5, settings=default_nav_settings())
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(np.array([-1.0, 1.0], np.float32))
    assert truncated and not terminated and info["reward_timeout"] == -1.0


def test_reset_option_loads_a_fixed_scene():
    scene = random_scene(np.random.default_rng(5), n_obstacles=5)
    env = NavEnv(settings=default_nav_settings())
    obs, info = env.reset(seed=0, options={"scene": scene})
    assert env.world is not None and env.world.scene is scene
    assert info["pose"] == scene.start
    assert obs[15] == pytest.approx(min(math.dist(scene.goal, (0, 0)), 10.0) / 10.0, abs=1e-6)


def test_random_worlds_keep_obstacles_apart_and_clear_of_start_and_goal():
    dist = WorldDistribution()
    rng = np.random.default_rng(0)
    for _ in range(50):
        scene = random_scene(rng, dist)
        assert dist.min_obstacles <= len(scene.obstacles) <= dist.max_obstacles
        for i, a in enumerate(scene.obstacles):
            assert math.hypot(a.x, a.y) >= a.bounding_radius + dist.start_margin
            assert math.dist((a.x, a.y), scene.goal) >= a.bounding_radius + dist.goal_margin
            for b in scene.obstacles[i + 1 :]:
                gap = math.dist((a.x, a.y), (b.x, b.y)) - a.bounding_radius - b.bounding_radius
                assert gap >= dist.obstacle_gap


def test_an_impossible_world_is_a_clear_error():
    from study.errors import SceneError

    crowded = WorldDistribution(obstacle_gap=5.0, max_attempts=50)
    with pytest.raises(SceneError, match="could not place 5 obstacles"):
        random_scene(np.random.default_rng(0), crowded, n_obstacles=5)


def test_rgb_render_draws_an_image():
    env = NavEnv(render_mode="rgb_array", settings=default_nav_settings())
    env.reset(seed=2)
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0
