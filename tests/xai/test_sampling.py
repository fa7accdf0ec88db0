"""Study-like drives: the robot frame keeps the scene's geometry; drives stop like the env."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study.nav import World, random_scene
from study.policy.network import random_actor
from study.protocol import default_nav_settings
from study.xai import AttributionError, Explainer
from study.xai.sampling import drive, in_robot_frame, rollout_attributions, study_like_scene


def test_robot_frame_keeps_what_the_robot_senses() -> None:
    scene = random_scene(np.random.default_rng(3), n_obstacles=5)
    turned = in_robot_frame(scene)
    assert (turned.start.x, turned.start.y, turned.start.yaw) == (0.0, 0.0, 0.0)
    before, after = World(scene, default_nav_settings()), World(turned, default_nav_settings())
    scan, turned_scan = before.scan(scene.start), after.scan(turned.start)
    np.testing.assert_allclose(turned_scan.distances, scan.distances, atol=1e-9)
    np.testing.assert_array_equal(turned_scan.hit_index, scan.hit_index)
    np.testing.assert_allclose(
        after.state(turned.start, turned_scan), before.state(scene.start, scan), atol=1e-6
    )


def test_study_like_scenes_face_the_goal_and_are_seeded() -> None:
    scene = study_like_scene(5, 2)
    assert abs(math.atan2(scene.goal[1], scene.goal[0])) < 1e-9
    assert len(scene.obstacles) == 5
    assert scene == study_like_scene(5, 2) and scene != study_like_scene(5, 3)


def test_drive_explains_each_state_and_stops_at_the_limit() -> None:
    explainer = Explainer(random_actor())
    scene = study_like_scene(0, 0)
    poses, sample = drive(explainer, scene, 12)
    assert len(sample) <= 12 and len(poses) == len(sample) + 1
    world = World(scene, default_nav_settings())
    for pose, state in zip(poses, sample.states, strict=False):
        np.testing.assert_array_equal(state, world.state(pose))
    assert sample.g.shape == (len(sample), 17) and sample.importance.shape == (len(sample), 5)


def test_rollout_concatenates_seeded_drives() -> None:
    explainer = Explainer(random_actor())
    scenes = [study_like_scene(1, episode) for episode in range(3)]
    sample = rollout_attributions(explainer, scenes, steps=5)
    again = rollout_attributions(explainer, scenes, steps=5)
    np.testing.assert_array_equal(sample.g, again.g)
    assert set(sample.episode.tolist()) == {0, 1, 2}
    assert sample.g_lidar.shape == (len(sample), 15) and sample.g_goal.shape == (len(sample), 2)


def test_rollout_needs_one_obstacle_count() -> None:
    scenes = [study_like_scene(0, 0), study_like_scene(0, 1, n_obstacles=4)]
    with pytest.raises(AttributionError, match="same number of obstacles"):
        rollout_attributions(Explainer(random_actor()), scenes, steps=2)
