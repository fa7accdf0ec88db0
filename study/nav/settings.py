"""The navigation settings the world needs, taken from a study protocol."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from study.protocol import (
    ActionSettings,
    GoalSettings,
    LidarSettings,
    Protocol,
    RewardSettings,
    RobotSettings,
    load_protocol,
)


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

    @classmethod
    def from_protocol(cls, protocol: Protocol) -> NavSettings:
        return cls(
            lidar=protocol.lidar,
            robot=protocol.robot,
            goal=protocol.goal,
            action=protocol.action,
            reward=protocol.reward,
            policy_hz=protocol.timing.policy_hz,
        )


@cache
def default_settings() -> NavSettings:
    """Settings of the shipped study protocol."""
    return NavSettings.from_protocol(load_protocol())
