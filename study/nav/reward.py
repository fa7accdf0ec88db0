"""The reward of SPEC section 3, term by term.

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

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from study.protocol import ActionSettings, RewardSettings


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
        return {f"reward_{name}": value for name, value in asdict(self).items()}


def jerk_max(limits: ActionSettings, policy_hz: float) -> float:
    """The largest possible squared jerk: sum over both components of (2 (hi - lo) f^2)^2."""
    f2 = policy_hz**2
    return (2 * (limits.v_max - limits.v_min) * f2) ** 2 + (
        2 * (limits.omega_max - limits.omega_min) * f2
    ) ** 2


def normalised_jerk(
    action: ArrayLike, previous: ArrayLike, before_previous: ArrayLike, *, j_max: float, policy_hz: float
) -> float:
    """``||(a_t - 2 a_{t-1} + a_{t-2}) f^2||^2 / J_max``, in [0, 1] for actions within the limits."""
    second_difference = (
        np.asarray(action, dtype=float)
        - 2 * np.asarray(previous, dtype=float)
        + np.asarray(before_previous, dtype=float)
    ) * policy_hz**2
    return float(second_difference @ second_difference) / j_max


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
