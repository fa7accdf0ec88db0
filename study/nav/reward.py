"""The paper's reward, term by term (docs/navigation.md).

============================  =====================================================
term                          value
============================  =====================================================
goal reached (d < 0.3 m)      +20, terminates
collision                     -20, terminates
timeout (step limit)          -1, truncates
jerk, every step              -1e-7 * ||(a_t - 2 a_{t-1} + a_{t-2}) f^2||^2 / J_max
time, every step              -0.001
distance keeping              -0.001 when the smallest lidar distance < 0.4 m
============================  =====================================================

Actions are in physical units (m/s, rad/s). ``J_max = sum_i (2 (hi_i - lo_i) f^2)^2``
is the largest possible squared jerk, so the normalised jerk is in [0, 1].
The per-step terms also apply on the step that ends an episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from study.nav.settings import ActionSettings, RewardSettings

Velocity = Sequence[float]
"""A physical action (v in m/s, omega in rad/s)."""


@dataclass(frozen=True)
class RewardTerms:
    """Every reward term of one step, apart; :attr:`total` is their sum."""

    goal: float
    collision: float
    timeout: float
    jerk: float
    time: float
    proximity: float

    @property
    def total(self) -> float:
        return self.goal + self.collision + self.timeout + self.jerk + self.time + self.proximity

    def as_info(self) -> dict[str, float]:
        """The terms keyed ``reward_<term>`` for a Gymnasium ``info`` dict."""
        return {
            "reward_goal": self.goal,
            "reward_collision": self.collision,
            "reward_timeout": self.timeout,
            "reward_jerk": self.jerk,
            "reward_time": self.time,
            "reward_proximity": self.proximity,
        }


def jerk_max(limits: ActionSettings, policy_hz: float) -> float:
    """The largest possible squared jerk: sum over both components of (2 (hi - lo) f^2)^2."""
    f2 = policy_hz**2
    return (2 * (limits.v_max - limits.v_min) * f2) ** 2 + (
        2 * (limits.omega_max - limits.omega_min) * f2
    ) ** 2


def normalised_jerk(
    action: Velocity,
    previous: Velocity,
    before_previous: Velocity,
    *,
    j_max: float,
    policy_hz: float,
) -> float:
    """``||(a_t - 2 a_{t-1} + a_{t-2}) f^2||^2 / J_max``: in [0, 1] for actions within limits."""
    f2 = policy_hz**2
    dv = (action[0] - 2 * previous[0] + before_previous[0]) * f2
    dw = (action[1] - 2 * previous[1] + before_previous[1]) * f2
    return (dv * dv + dw * dw) / j_max


def reward_terms(
    *,
    jerk: float,
    min_lidar_distance: float,
    reached_goal: bool,
    collided: bool,
    timed_out: bool,
    settings: RewardSettings,
) -> RewardTerms:
    """All terms of one step from its events and its normalised jerk."""
    return RewardTerms(
        goal=settings.goal if reached_goal else 0.0,
        collision=settings.collision if collided else 0.0,
        timeout=settings.timeout if timed_out else 0.0,
        jerk=-settings.jerk_weight * jerk,
        time=settings.time,
        proximity=settings.proximity if min_lidar_distance < settings.proximity_m else 0.0,
    )
