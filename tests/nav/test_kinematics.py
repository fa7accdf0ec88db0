"""Action mapping and unicycle integration (docs/navigation.md)."""

from __future__ import annotations

import math

import pytest

from study.nav.geometry import Pose
from study.nav.kinematics import to_velocity, unicycle_step
from study.protocol import default_nav_settings

LIMITS = default_nav_settings().action


@pytest.mark.parametrize(
    ("action", "expected"),
    [
        ((-1, -1), (0.0, -1.0)),
        ((1, 1), (0.5, 1.0)),
        ((0, 0), (0.25, 0.0)),
        ((0.5, -0.3), (0.375, -0.3)),
    ],
)
def test_network_actions_map_affinely(action, expected):
    assert to_velocity(action, LIMITS) == pytest.approx(expected)


def test_out_of_range_actions_are_clipped():
    assert to_velocity((3.0, -7.0), LIMITS) == pytest.approx((0.5, -1.0))


def test_unicycle_moves_along_the_heading_then_turns():
    pose = unicycle_step(Pose(1.0, 2.0, math.pi / 2), 0.5, 1.0, 0.1)
    assert (pose.x, pose.y) == pytest.approx((1.0, 2.05))
    assert pose.yaw == pytest.approx(math.pi / 2 + 0.1)


def test_heading_stays_wrapped():
    pose = Pose(0.0, 0.0, math.pi - 0.05)
    for _ in range(3):
        pose = unicycle_step(pose, 0.0, 1.0, 0.1)
    assert -math.pi < pose.yaw <= math.pi
    assert pose.yaw == pytest.approx(math.pi - 0.05 + 0.3 - 2 * math.pi)
