"""Lidar and clearance against hand-computed cases (docs/navigation.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study.errors import SceneError
from study.nav.geometry import NO_HIT, Obstacle, Pose, Scene, clearance
from study.nav.world import World
from study.protocol import default_nav_settings


def box(oid: str, x: float, y: float, *, yaw: float = 0.0, length: float = 1.0, width: float = 1.0):
    return Obstacle(oid, "box", "box", x, y, yaw, length, width, 0.5)


def circle(oid: str, x: float, y: float, diameter: float = 1.0):
    return Obstacle(oid, "plant", "circle", x, y, 0.0, diameter, diameter, 1.0)


ORIGIN = Pose(0.0, 0.0, 0.0)


def scan(*obstacles: Obstacle, pose: Pose = ORIGIN):
    scene = Scene(start=pose, goal=(10.0, 0.0), obstacles=obstacles)
    return World(scene, default_nav_settings()).scan(pose)


def test_box_straight_ahead_reads_distance_to_its_near_face():
    result = scan(box("o1", 3.0, 0.0))  # near face at x = 2.5
    assert result.distances[0] == pytest.approx(2.5)
    assert result.hit_index[0] == 0
    # ray 10 deg left still hits the near face: x = 2.5 -> distance 2.5 / cos(10 deg)
    assert result.distances[10] == pytest.approx(2.5 / math.cos(math.radians(10)))


def test_circle_at_ninety_degrees_is_hit_by_ray_90():
    result = scan(circle("o1", 0.0, 2.0, diameter=1.0))
    assert result.distances[90] == pytest.approx(1.5)
    assert result.hit_index[90] == 0
    assert result.hit_index[270] == NO_HIT


def test_heading_rotates_the_scan():
    # facing +y, the circle at (0, 2) is straight ahead on ray 0
    result = scan(circle("o1", 0.0, 2.0), pose=Pose(0.0, 0.0, math.pi / 2))
    assert result.distances[0] == pytest.approx(1.5)
    assert result.hit_index[0] == 0


def test_occlusion_nearer_object_wins_the_ray_and_its_id():
    obstacles = (box("far", 4.0, 0.0), circle("near", 2.0, 0.0, diameter=0.6))
    result = scan(*obstacles)
    assert result.distances[0] == pytest.approx(1.7)
    assert result.hit_index[0] == 1
    # the circle spans +-8.6 deg, the box behind it only +-8.1 deg: fully occluded
    assert set(result.hit_ids(Scene(Pose(0, 0, 0), (10, 0), obstacles))) == {"near", None}


def test_no_hit_reads_full_range():
    result = scan(box("o1", 8.0, 0.0))  # beyond 6 m
    assert np.all(result.distances == 6.0)
    assert np.all(result.hit_index == NO_HIT)
    empty = scan()
    assert np.all(empty.distances == 6.0) and np.all(empty.hit_index == NO_HIT)


def test_rotated_box_is_hit_on_its_corner():
    # a unit square rotated 45 deg centred at (3, 0): its corner points at the robot
    result = scan(box("o1", 3.0, 0.0, yaw=math.pi / 4))
    assert result.distances[0] == pytest.approx(3.0 - math.sqrt(2) / 2)
    # a ray 5 deg left hits the edge x - y = 3 - 0.707 that leaves the corner at 45 deg
    a = math.radians(5)
    expected = (3.0 - math.sqrt(2) / 2) / (math.cos(a) - math.sin(a))
    assert result.distances[5] == pytest.approx(expected)


def test_sensor_inside_an_obstacle_reads_zero():
    result = scan(box("o1", 0.0, 0.0, length=2.0, width=2.0))
    assert np.all(result.distances == 0.0)
    assert np.all(result.hit_index == 0)


def test_clearance_of_box_and_circle():
    scene = Scene(Pose(0, 0, 0), (5, 0), (box("b", 3.0, 0.0), circle("c", 0.0, -2.0, 1.0)))
    assert clearance(scene.arrays, 0.0, 0.0) == pytest.approx(1.5)  # circle surface at y=-1.5
    assert clearance(scene.arrays, 3.0, 2.0) == pytest.approx(1.5)  # above the box top face
    assert clearance(scene.arrays, 4.5, 1.5) == pytest.approx(math.hypot(1.0, 1.0))  # corner
    assert clearance(scene.arrays, 3.0, 0.2) == pytest.approx(-0.3)  # inside: negative


def test_scene_round_trips_through_its_dict_form():
    scene = Scene(
        Pose(0.5, -1.0, 0.3), (4.0, 2.0), (box("o1", 2, 0, yaw=0.4), circle("o2", 1, 1)), id="s1"
    )
    again = Scene.from_dict(scene.to_dict())
    assert again == scene


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("goal"), "missing key 'goal'"),
        (lambda d: d["obstacles"][0].update(shape="triangle"), "shape must be"),
        (lambda d: d["obstacles"][0].update(length=-1.0), "positive size"),
        (lambda d: d["start"].update(x=float("nan")), "finite number"),
    ],
)
def test_malformed_scene_description_is_a_clear_error(mutate, message):
    data = Scene(Pose(0, 0, 0), (4.0, 0.0), (box("o1", 2, 0),), id="bad").to_dict()
    mutate(data)
    with pytest.raises(SceneError, match=message):
        Scene.from_dict(data)


def test_duplicate_obstacle_ids_are_refused():
    with pytest.raises(SceneError, match="unique"):
        Scene(Pose(0, 0, 0), (4, 0), (box("o1", 2, 0), box("o1", 3, 3)))


def reference_cast(scene: Scene, pose: Pose, rays: int = 360, max_range: float = 6.0):
    """One ray at a time, one obstacle at a time: the obviously-correct slow version."""
    distances, hits = [], []
    for k in range(rays):
        a = pose.yaw + 2 * math.pi * k / rays
        d = (math.cos(a), math.sin(a))
        best, best_index = math.inf, NO_HIT
        for index, o in enumerate(scene.obstacles):
            rx, ry = pose.x - o.x, pose.y - o.y
            if o.shape == "circle":
                b = rx * d[0] + ry * d[1]
                c = rx * rx + ry * ry - (o.length / 2) ** 2
                disc = b * b - c
                if disc < 0:
                    continue
                t = 0.0 if c <= 0 else -b - math.sqrt(disc)
            else:
                cy, sy = math.cos(o.yaw), math.sin(o.yaw)
                p = (cy * rx + sy * ry, -sy * rx + cy * ry)
                q = (cy * d[0] + sy * d[1], -sy * d[0] + cy * d[1])
                near, far = -math.inf, math.inf
                for axis, half in ((0, o.length / 2), (1, o.width / 2)):
                    if abs(q[axis]) < 1e-15:
                        if abs(p[axis]) > half:
                            near = math.inf
                        continue
                    t1, t2 = (-half - p[axis]) / q[axis], (half - p[axis]) / q[axis]
                    near, far = max(near, min(t1, t2)), min(far, max(t1, t2))
                if near > far or far < 0:
                    continue
                t = max(near, 0.0)
            if t >= 0 and t < best:
                best, best_index = t, index
        if best < max_range:
            distances.append(best)
            hits.append(best_index)
        else:
            distances.append(max_range)
            hits.append(NO_HIT)
    return np.array(distances), np.array(hits)


@pytest.mark.parametrize("seed", range(8))
def test_vectorised_cast_matches_the_per_ray_reference_in_random_worlds(seed):
    from study.nav.worlds import random_scene

    rng = np.random.default_rng(seed)
    scene = random_scene(rng, n_obstacles=5)
    for _ in range(5):
        pose = Pose(*rng.uniform(-2, 4, size=2), rng.uniform(-math.pi, math.pi))
        result = World(scene, default_nav_settings()).scan(pose)
        distances, hits = reference_cast(scene, pose)
        np.testing.assert_allclose(result.distances, distances, atol=1e-9)
        assert np.array_equal(result.hit_index, hits)
        assert result.clearance == pytest.approx(clearance(scene.arrays, pose.x, pose.y))
