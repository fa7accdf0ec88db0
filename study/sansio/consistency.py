"""The server's check of a reported ``state`` against its own kinematics and lidar (protocol 1.3.0).

Pure functions, no I/O. A headset that integrates the ``step`` velocities and
casts its lidar with the float64 arithmetic of ``protocols/headset-protocol.md``
(section 1 and 6) agrees with :func:`pose_problem` and :func:`lidar_problem` to
rounding; an app with another yaw convention, clockwise rays or physics-engine
ray casts does not, and learns so at its first trial.

>>> pose_problem(Pose(0.0, 0.0, 0.0), Pose(0.0, 0.01, 0.0)) is None
True
>>> pose_problem(Pose(0.0, 0.0, 0.0), Pose(5.0, 0.0, 0.0))[:40]
'the reported pose (x 5.0000, y 0.0000, y'
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

from study.nav.geometry import NO_HIT, Pose, cast_rays
from study.nav.sensing import wrap_angle
from study.nav.world import World

POSE_TOLERANCE_M: Final = 0.02
"""Largest Euclidean distance of the reported (x, y) from the server's integration."""

YAW_TOLERANCE_RAD: Final = 0.02
"""Largest |yaw difference| (wrapped) of the reported pose from the server's integration."""

LIDAR_TOLERANCE_M: Final = 0.01
"""Largest |d - d_server| of a ray that agrees."""

GRAZING_TURN_RAD: Final = 1e-4
"""How far a disagreeing ray is turned each way to see whether it grazes an edge."""


def pose_problem(expected: Pose, reported: Pose) -> str | None:
    """Why ``reported`` is not the server's ``expected`` pose (beyond the tolerances), or None."""
    gap = math.hypot(reported.x - expected.x, reported.y - expected.y)
    turn = abs(wrap_angle(reported.yaw - expected.yaw))
    if gap <= POSE_TOLERANCE_M and turn <= YAW_TOLERANCE_RAD:
        return None
    return (
        f"the reported pose {_pose_text(reported)} is {gap:.4f} m and {turn:.4f} rad from the "
        f"server's integration {_pose_text(expected)} (tolerance {POSE_TOLERANCE_M} m, "
        f"{YAW_TOLERANCE_RAD} rad); integrate each step's velocity by explicit Euler for "
        "1 / policy_hz s (x += v cos(yaw) dt, y += v sin(yaw) dt, then yaw += omega dt, "
        "yaw counter-clockwise from +x, radians)"
    )


def lidar_problem(
    world: World,
    pose: Pose,
    distances: NDArray[np.float64],
    hit_index: NDArray[np.int64],
) -> str | None:
    """Why the reported lidar is not the server's cast at ``pose``, or None when it agrees.

    ``hit_index`` holds the scene's obstacle index per ray (``NO_HIT`` for none).
    A ray agrees when its hit index is the server's and its distance is within
    :data:`LIDAR_TOLERANCE_M`. A disagreeing ray is excused when it grazes an
    edge: the server's casts of that ray turned by -/+ :data:`GRAZING_TURN_RAD`
    differ from each other (another hit, or distances further apart than the
    tolerance) and the headset's reading matches one of the server's three
    readings (same hit, distance within the tolerance of, or between, the
    distances of the readings with that hit).
    """
    scan = world.scan(pose)
    bad = (scan.hit_index != hit_index) | (np.abs(scan.distances - distances) > LIDAR_TOLERANCE_M)
    if not bad.any():
        return None
    rays = np.flatnonzero(bad)
    angles = rays * (2.0 * math.pi / len(distances))
    turned = []
    for sign in (-1.0, 1.0):
        a = angles + sign * GRAZING_TURN_RAD
        directions = np.stack([np.cos(a), np.sin(a)], axis=1)
        d, index, _ = cast_rays(world.scene.arrays, pose, directions, world.settings.lidar.range_m)
        turned.append((d, index))
    (d_minus, i_minus), (d_plus, i_plus) = turned
    for k, ray in enumerate(rays.tolist()):
        readings = (
            (int(scan.hit_index[ray]), float(scan.distances[ray])),
            (int(i_minus[k]), float(d_minus[k])),
            (int(i_plus[k]), float(d_plus[k])),
        )
        at_edge = readings[1][0] != readings[2][0] or (
            abs(readings[1][1] - readings[2][1]) > LIDAR_TOLERANCE_M
        )
        reported = (int(hit_index[ray]), float(distances[ray]))
        same_hit = [d for i, d in readings if i == reported[0]]
        if (
            at_edge
            and same_hit
            and min(same_hit) - LIDAR_TOLERANCE_M
            <= reported[1]
            <= max(same_hit) + LIDAR_TOLERANCE_M
        ):
            continue
        ids = world.scene.obstacle_ids
        return (
            f"ray {ray} reads {_reading(reported, ids)} but the server's cast at the reported pose "
            f"{_pose_text(pose)} reads {_reading(readings[0], ids)} (tolerance "
            f"{LIDAR_TOLERANCE_M} m and the same hit); cast ray i at heading + i * 360 / rays "
            "degrees counter-clockwise from the robot's centre against the obstacles' footprints"
        )
    return None


def _reading(reading: tuple[int, float], ids: tuple[str, ...]) -> str:
    index, distance = reading
    return f"{distance:.4f} m, hit {'nothing' if index == NO_HIT else ids[index]}"


def _pose_text(pose: Pose) -> str:
    return f"(x {pose.x:.4f}, y {pose.y:.4f}, yaw {pose.yaw:.4f})"
