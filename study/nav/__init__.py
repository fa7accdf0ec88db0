"""The 2-D lidar navigation world: geometry, sensing, kinematics, reward and the Gymnasium env."""

from study.nav.env import ENV_ID, NavEnv, register
from study.nav.geometry import NO_HIT, Obstacle, Pose, Scene, cast_rays, clearance
from study.nav.settings import NavSettings
from study.nav.world import Scan, World
from study.nav.worlds import WorldDistribution, random_scene

__all__ = [
    "ENV_ID",
    "NO_HIT",
    "NavEnv",
    "NavSettings",
    "Obstacle",
    "Pose",
    "Scan",
    "Scene",
    "World",
    "WorldDistribution",
    "cast_rays",
    "clearance",
    "random_scene",
    "register",
]

register()
