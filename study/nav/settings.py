"""The settings the navigation world runs on: sensor, robot, goal, action limits, reward, rate.

The world knows nothing of where they come from: whoever builds a
:class:`~study.nav.world.World` or :class:`~study.nav.env.NavEnv` passes them.
The study's are :attr:`study.protocol.Protocol.nav`, loaded from the
protocol's ``lidar``, ``robot``, ``goal``, ``action`` and ``reward`` sections.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LidarSettings:
    """The 2-D lidar: ray count, range and the min-pooled sectors of the state."""

    rays: int
    range_m: float
    sectors: int


@dataclass(frozen=True)
class RobotSettings:
    """The robot disc."""

    radius_m: float


@dataclass(frozen=True)
class GoalSettings:
    """Goal-reached radius and the distance cap of the goal's state entry."""

    reached_m: float
    distance_cap_m: float


@dataclass(frozen=True)
class ActionSettings:
    """Physical action limits; the network acts in [-1, 1]^2 and is mapped affinely."""

    v_min: float
    v_max: float
    omega_min: float
    omega_max: float


@dataclass(frozen=True)
class RewardSettings:
    """Reward terms of the paper (docs/navigation.md)."""

    goal: float
    collision: float
    timeout: float
    jerk_weight: float
    time: float
    proximity: float
    proximity_m: float


@dataclass(frozen=True)
class NavSettings:
    """Sensor, robot, goal, action and reward settings plus the policy rate."""

    lidar: LidarSettings
    robot: RobotSettings
    goal: GoalSettings
    action: ActionSettings
    reward: RewardSettings
    policy_hz: float

    @property
    def dt(self) -> float:
        """Seconds per policy step."""
        return 1.0 / self.policy_hz

    @property
    def state_size(self) -> int:
        """Lidar sectors plus the two goal entries (17 in the paper)."""
        return self.lidar.sectors + 2
