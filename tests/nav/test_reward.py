"""Each reward term of the paper on constructed transitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from study.nav.reward import jerk_max, normalised_jerk, reward_terms
from study.protocol import default_nav_settings

SETTINGS = default_nav_settings()
J_MAX = jerk_max(SETTINGS.action, SETTINGS.policy_hz)


def terms(**overrides):
    kwargs = dict(
        jerk=0.0,
        min_lidar_distance=5.0,
        reached_goal=False,
        collided=False,
        timed_out=False,
        settings=SETTINGS.reward,
    )
    kwargs.update(overrides)
    return reward_terms(**kwargs)


def test_j_max_is_the_largest_squared_second_difference():
    # (2 * 0.5 * 100)^2 + (2 * 2.0 * 100)^2 with v in [0, 0.5], omega in [-1, 1], f = 10
    assert pytest.approx(100.0**2 + 400.0**2) == J_MAX
    worst = normalised_jerk([0.5, 1.0], [0.0, -1.0], [0.5, 1.0], j_max=J_MAX, policy_hz=10.0)
    assert worst == pytest.approx(1.0)


def test_constant_and_linearly_changing_actions_have_no_jerk():
    assert normalised_jerk([0.3, 0.2], [0.3, 0.2], [0.3, 0.2], j_max=J_MAX, policy_hz=10.0) == 0.0
    assert normalised_jerk(
        [0.3, 0.3], [0.2, 0.2], [0.1, 0.1], j_max=J_MAX, policy_hz=10.0
    ) == pytest.approx(0.0)


def test_jerk_term_value_on_a_hand_computed_transition():
    # second difference (0.1, 0.5) * f^2 = (10, 50): squared norm 2600
    jerk = normalised_jerk([0.2, 0.5], [0.1, 0.0], [0.1, 0.0], j_max=J_MAX, policy_hz=10.0)
    assert jerk == pytest.approx(2600.0 / 170000.0)
    assert terms(jerk=jerk).jerk == pytest.approx(-1e-7 * 2600.0 / 170000.0)


limits_v = st.floats(0.0, 0.5)
limits_w = st.floats(-1.0, 1.0)


@given(limits_v, limits_w, limits_v, limits_w, limits_v, limits_w)
def test_normalised_jerk_is_bounded_in_unit_interval(v0, w0, v1, w1, v2, w2):
    jerk = normalised_jerk([v0, w0], [v1, w1], [v2, w2], j_max=J_MAX, policy_hz=10.0)
    assert 0.0 <= jerk <= 1.0 + 1e-12


def test_sparse_terms():
    assert terms(reached_goal=True).goal == 20.0
    assert terms(collided=True).collision == -20.0
    assert terms(timed_out=True).timeout == -1.0
    quiet = terms()
    assert (quiet.goal, quiet.collision, quiet.timeout) == (0.0, 0.0, 0.0)


def test_time_penalty_every_step_and_distance_keeping_below_0_4_m():
    assert terms().time == -0.001
    assert terms(min_lidar_distance=0.39).proximity == -0.001
    assert terms(min_lidar_distance=0.4).proximity == 0.0


def test_total_is_the_sum_of_the_terms_and_info_names_them():
    t = terms(reached_goal=True, min_lidar_distance=0.1, jerk=0.5)
    assert t.total == pytest.approx(20.0 - 0.001 - 0.001 - 0.5e-7)
    info = t.as_info()
    assert set(info) == {
        f"reward_{k}" for k in ("goal", "collision", "timeout", "jerk", "time", "proximity")
    }
    assert math.isclose(sum(info.values()), t.total)
    assert np.isfinite(list(info.values())).all()
