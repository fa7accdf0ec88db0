"""Cousineau-Morey within-subject CIs, checked against computations independent of the code.

pingouin (0.7.0) offers no within-subject CI to compare with; the checks are a
by-hand computation from Morey's (2008) formula with plain loops, and, for two
conditions, the identity with the paired t test: with J = 2 the normalised score of
condition 1 is M + d/2 (d the participant's difference), so the Morey half-width is
the half-width of scipy's paired-t CI of the difference divided by sqrt(2).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from analysis.intervals import morey_ci

SCORES = [
    [4.0, 5.0, 7.0],
    [2.0, 4.0, 5.0],
    [5.0, 5.0, 6.0],
    [3.0, 6.0, 6.0],
]
"""Four participants, three conditions (a small Likert-like example)."""


def _by_hand(rows: list[list[float]], level: float) -> list[float]:
    n, conditions = len(rows), len(rows[0])
    grand = sum(sum(r) for r in rows) / (n * conditions)
    normalised = [[y - sum(r) / conditions + grand for y in r] for r in rows]
    t = stats.t.ppf(1 - (1 - level) / 2, n - 1)
    half = []
    for j in range(conditions):
        column = [row[j] for row in normalised]
        mean = sum(column) / n
        variance = sum((y - mean) ** 2 for y in column) / (n - 1)
        half.append(t * math.sqrt(variance * conditions / (conditions - 1) / n))
    return half


def test_the_half_widths_are_morey_s_formula_computed_by_hand() -> None:
    means, half = morey_ci(SCORES)
    np.testing.assert_allclose(means, [3.5, 5.0, 6.0])
    np.testing.assert_allclose(half, _by_hand(SCORES, 0.95), rtol=1e-12)
    np.testing.assert_allclose(morey_ci(SCORES, 0.90)[1], _by_hand(SCORES, 0.90), rtol=1e-12)


def test_with_two_conditions_it_is_the_paired_t_ci_over_root_two() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(4.0, 1.0, 24)
    b = a + rng.normal(0.5, 0.6, 24)
    paired = stats.ttest_rel(b, a).confidence_interval(0.95)
    _, half = morey_ci(np.column_stack([a, b]))
    expected = (paired.high - paired.low) / 2 / math.sqrt(2)
    np.testing.assert_allclose(half, [expected, expected], rtol=1e-12)


def test_participants_overall_levels_do_not_widen_the_interval() -> None:
    """Adding a constant per participant changes a between-subject CI, not this one."""
    shifted = np.asarray(SCORES) + np.array([[0.0], [3.0], [-2.0], [10.0]])
    np.testing.assert_allclose(morey_ci(shifted)[1], morey_ci(SCORES)[1], rtol=1e-12)


def test_incomplete_participants_are_left_out_and_too_few_give_nan() -> None:
    with_gap = [*SCORES, [1.0, math.nan, 2.0]]
    np.testing.assert_allclose(morey_ci(with_gap)[1], morey_ci(SCORES)[1])
    assert np.isnan(morey_ci([[1.0, 2.0, 3.0]])[1]).all()
    with pytest.raises(ValueError, match="participants x conditions"):
        morey_ci([1.0, 2.0])
