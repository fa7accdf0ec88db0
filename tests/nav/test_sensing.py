"""Sector pooling, goal polar form and the 17-value state (docs/navigation.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study.nav.geometry import Pose
from study.nav.sensing import (
    goal_polar,
    make_state,
    pool_sectors,
    pooled_ray_index,
    sector_ray_index,
    wrap_angle,
)
from study.protocol import default_nav_settings


def test_sector_zero_is_centred_on_the_heading_and_wraps_around():
    index = sector_ray_index(360, 15)
    assert index.shape == (15, 24)
    assert list(index[0]) == [*range(348, 360), *range(12)]
    assert list(index[1]) == list(range(12, 36))
    assert sorted(index.ravel()) == list(range(360))


def test_pooling_takes_the_minimum_of_each_sector_including_the_wrapped_rays():
    scan = np.full(360, 6.0)
    scan[355] = 1.0  # 5 deg right of the heading: sector 0
    scan[12] = 2.0  # first ray of sector 1
    scan[11] = 3.0  # last ray of sector 0, but 355 is smaller
    scan[347] = 0.5  # last ray of sector 14
    pooled = pool_sectors(scan, 15)
    assert pooled[0] == 1.0 and pooled[1] == 2.0 and pooled[14] == 0.5
    assert np.all(pooled[2:14] == 6.0)


def test_pooling_works_on_a_batch():
    scans = np.random.default_rng(0).uniform(0, 6, size=(4, 360))
    pooled = pool_sectors(scans, 15)
    assert pooled.shape == (4, 15)
    assert np.array_equal(pooled[2], pool_sectors(scans[2], 15))


def test_pooled_ray_breaks_ties_towards_the_sector_centre():
    scan = np.full(360, 6.0)
    scan[[3, 5, 358]] = 2.0  # three equal minima in sector 0: offsets +3, +5, -2
    assert pooled_ray_index(scan, 15)[0] == 358
    scan[[359, 1]] = 2.0  # offsets -1 and +1 tie for nearest: the clockwise (-1) wins
    assert pooled_ray_index(scan, 15)[0] == 359
    scan[0] = 2.0
    assert pooled_ray_index(scan, 15)[0] == 0
    # with distinct distances the smallest wins wherever it is
    scan[20] = 1.0
    assert pooled_ray_index(scan, 15)[0] == 0 and pooled_ray_index(scan, 15)[1] == 20


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [(0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi / 2, -math.pi / 2)],
)
def test_wrap_angle_lands_in_minus_pi_exclusive_to_pi(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped)


def test_goal_polar_is_relative_to_the_heading():
    distance, bearing = goal_polar(Pose(1.0, 1.0, math.pi / 2), (0.0, 1.0))
    assert distance == pytest.approx(1.0)
    assert bearing == pytest.approx(math.pi / 2)  # goal to the robot's left


def test_state_layout_and_caps():
    settings = default_nav_settings()
    scan = np.full(360, 6.0)
    scan[0] = 3.0
    state = make_state(scan, Pose(0.0, 0.0, 0.0), (0.0, -20.0), settings)
    assert state.dtype == np.float32 and state.shape == (17,)
    assert state[0] == pytest.approx(0.5) and np.all(state[1:15] == 1.0)
    assert state[15] == pytest.approx(1.0)  # min(20, 10) / 10
    assert state[16] == pytest.approx(-0.5)  # goal to the right: -pi/2 / pi
