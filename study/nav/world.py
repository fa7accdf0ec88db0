"""One scene under the robot's sensor: scans, states, collisions and motion.

:class:`World` is the simulator core shared by the Gymnasium env, the
scenario validator and the virtual headset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from study.nav.geometry import (
    NO_HIT,
    FloatArray,
    IntArray,
    Pose,
    Scene,
    cast_rays,
    clearance,
    ray_directions,
)
from study.nav.kinematics import to_velocity, unicycle_step
from study.nav.sensing import goal_polar, make_state
from study.nav.settings import NavSettings


@dataclass(frozen=True)
class Scan:
    """One lidar scan: per-ray distance in metres, the hit obstacle's index (or ``NO_HIT``),
    and the sensor's clearance (signed distance to the nearest obstacle surface)."""

    distances: FloatArray
    hit_index: IntArray
    clearance: float

    def hit_ids(self, scene: Scene) -> list[str | None]:
        """Per-ray obstacle ids (``None`` where a ray hits nothing)."""
        ids = scene.obstacle_ids
        return [None if i == NO_HIT else ids[i] for i in self.hit_index.tolist()]


@dataclass(frozen=True)
class World:
    """A scene with the settings of the robot that moves through it."""

    scene: Scene
    settings: NavSettings
    directions: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "directions", ray_directions(self.settings.lidar.rays))

    def scan(self, pose: Pose) -> Scan:
        return Scan(
            *cast_rays(self.scene.arrays, pose, self.directions, self.settings.lidar.range_m)
        )

    def state(self, pose: Pose, scan: Scan | None = None) -> NDArray[np.float32]:
        """The policy's 17-value state at ``pose``."""
        scan = scan if scan is not None else self.scan(pose)
        return make_state(scan.distances, pose, self.scene.goal, self.settings)

    def collides(self, pose: Pose, scan: Scan | None = None) -> bool:
        """Whether the nearest obstacle is closer than the robot radius (``scan``: at ``pose``)."""
        gap = scan.clearance if scan is not None else clearance(self.scene.arrays, pose.x, pose.y)
        return gap < self.settings.robot.radius_m

    def reached_goal(self, pose: Pose) -> bool:
        return goal_polar(pose, self.scene.goal)[0] < self.settings.goal.reached_m

    def move(self, pose: Pose, action: NDArray[np.floating] | tuple[float, float]) -> Pose:
        """The pose one policy step after applying a network action in [-1, 1]^2."""
        v, omega = to_velocity(action, self.settings.action)
        return unicycle_step(pose, v, omega, self.settings.dt)
