"""Action mapping and unicycle kinematics at the policy rate."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from study.nav.geometry import Pose
from study.nav.sensing import wrap_angle
from study.nav.settings import ActionSettings


def to_velocity(action: ArrayLike, limits: ActionSettings) -> tuple[float, float]:
    """Map a network action in [-1, 1]^2 affinely to (v, omega); out-of-range actions are clipped.

    With the paper's limits: ``v = (a0 + 1) / 2 * 0.5`` and ``omega = a1 * 1.0``.
    """
    raw = np.asarray(action, dtype=float).reshape(-1)
    if raw.shape != (2,):
        raise ValueError(f"an action has 2 values (v, omega), got shape {np.shape(action)}")
    a0, a1 = (min(max(value, -1.0), 1.0) for value in raw.tolist())
    v = limits.v_min + (a0 + 1.0) / 2.0 * (limits.v_max - limits.v_min)
    omega = limits.omega_min + (a1 + 1.0) / 2.0 * (limits.omega_max - limits.omega_min)
    return v, omega


def unicycle_step(pose: Pose, v: float, omega: float, dt: float) -> Pose:
    """Advance a unicycle one step by explicit Euler: move along the heading, then turn.

    Euler at the policy rate is the integration the headset's own simulator
    repeats (protocols/headset-protocol.md), so both sides agree to the bit.
    """
    return Pose(
        x=pose.x + v * math.cos(pose.yaw) * dt,
        y=pose.y + v * math.sin(pose.yaw) * dt,
        yaw=wrap_angle(pose.yaw + omega * dt),
    )
