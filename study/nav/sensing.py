"""From a lidar scan and a goal to the policy's state (docs/navigation.md).

``s = [L (sectors), G (2)]``: ``L_k`` is the minimum distance in sector ``k``
divided by the range, sector 0 centred on the heading; ``G = (min(d, cap) / cap,
theta / pi)`` with ``theta`` the goal's bearing relative to the heading in
(-pi, pi].
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from numpy.typing import NDArray

from study.nav.geometry import FloatArray, IntArray, Pose
from study.nav.settings import NavSettings


@cache
def sector_ray_index(rays: int, sectors: int) -> IntArray:
    """Ray indices of each sector, shape (sectors, rays // sectors).

    Sector k holds rays ``w*k - w/2 .. w*k + w/2 - 1`` (mod ``rays``) for
    sector width ``w``, so sector 0 is centred on ray 0 (the heading).
    """
    width = rays // sectors
    start = np.arange(sectors)[:, None] * width - width // 2
    index = (start + np.arange(width)[None, :]) % rays
    index.setflags(write=False)
    return index


def pool_sectors(distances: FloatArray, sectors: int) -> FloatArray:
    """Minimum distance per sector; works on one scan (R,) or a batch (..., R)."""
    index = sector_ray_index(distances.shape[-1], sectors)
    pooled: FloatArray = distances[..., index].min(axis=-1)
    return pooled


def pooled_ray_index(distances: FloatArray, sectors: int) -> NDArray[np.int64]:
    """Per sector, the ray with the smallest distance (the ray min-pooling keeps).

    Ties go to the ray nearest the sector's centre; between two rays equally
    near, the clockwise one (lower offset) wins. Works on one scan (R,) or a
    batch (..., R), giving (sectors,) or (..., sectors).
    """
    ordered = _centre_first_ray_index(distances.shape[-1], sectors)
    choice = np.argmin(distances[..., ordered], axis=-1)
    return ordered[np.arange(sectors), choice]


@cache
def _centre_first_ray_index(rays: int, sectors: int) -> IntArray:
    """:func:`sector_ray_index` with each sector's rays ordered by distance from its centre.

    argmin's first-wins then picks the ray nearest the centre (cached: the
    live explanation path calls :func:`pooled_ray_index` every policy step).
    """
    index = sector_ray_index(rays, sectors)
    width = index.shape[1]
    offsets = np.arange(width) - width // 2
    centre_first = np.argsort(np.abs(offsets) * 2 - (offsets < 0), kind="stable")
    ordered = index[:, centre_first]
    ordered.setflags(write=False)
    return ordered


def wrap_angle(angle: float) -> float:
    """Wrap an angle into (-pi, pi]."""
    wrapped = math.remainder(angle, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def goal_polar(pose: Pose, goal: tuple[float, float]) -> tuple[float, float]:
    """Distance to the goal and its bearing relative to the heading, in (-pi, pi]."""
    dx, dy = goal[0] - pose.x, goal[1] - pose.y
    return math.hypot(dx, dy), wrap_angle(math.atan2(dy, dx) - pose.yaw)


def make_state(
    distances: FloatArray,
    pose: Pose,
    goal: tuple[float, float],
    settings: NavSettings,
) -> NDArray[np.float32]:
    """The 17-value float32 state from a full scan, the robot pose and the goal."""
    pooled = pool_sectors(distances, settings.lidar.sectors) / settings.lidar.range_m
    distance, bearing = goal_polar(pose, goal)
    cap = settings.goal.distance_cap_m
    state = np.empty(settings.state_size, dtype=np.float32)
    state[:-2] = pooled
    state[-2] = min(distance, cap) / cap
    state[-1] = bearing / math.pi
    return state
