"""The trial score against scipy (docs/xai.md): one trial and whole tables of trials."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.stats import kendalltau

from study.scoring import kendall_tau_b, ranking_tau, ranking_taus, ranks_of


def test_ranks_follow_the_object_order():
    assert ranks_of(["o3", "o1", "o2"], ["o1", "o2", "o3"]) == [2, 3, 1]


def test_a_trial_score_is_tau_b_of_importance_against_minus_rank() -> None:
    # importance o1..o5 with one tie (o2 = o3); ranking o1, o3, o2, o4, o5.
    # 9 concordant pairs, 0 discordant, 1 pair tied in importance only:
    # tau_b = 9 / sqrt(10 * 9) (Kendall 1945, hand count). Agreement is +1.
    importance = [0.9, 0.5, 0.5, 0.2, 0.0]
    assert ranking_tau([1, 3, 2, 4, 5], importance) == pytest.approx(9 / math.sqrt(90))
    assert ranking_tau([1, 2, 3, 4, 5], [5, 4, 3, 2, 1]) == pytest.approx(1.0)
    assert ranking_tau([5, 4, 3, 2, 1], [5, 4, 3, 2, 1]) == pytest.approx(-1.0)
    assert math.isnan(ranking_tau([1, 2, 3, 4, 5], [0.0] * 5))
    rng = np.random.default_rng(0)
    ranks = np.array([rng.permutation(5) + 1 for _ in range(50)], float)
    importance_rows = rng.choice([0.0, 0.2, 0.5, 0.9], size=(50, 5))
    table = ranking_taus(ranks, importance_rows)
    np.testing.assert_array_equal(table, kendall_tau_b(-ranks, importance_rows))
    for row, expected in zip(zip(ranks, importance_rows, strict=True), table, strict=True):
        assert ranking_tau(*row) == pytest.approx(expected, nan_ok=True)  # the one-row case


def pairs_of(ranks: list[int], importance: list[float]) -> list[tuple[float, float]]:
    """A trial as the (x, y) pairs of the scipy check: x = -rank, y = importance."""
    return [(-r, g) for r, g in zip(ranks, importance, strict=True)]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3)), min_size=2, max_size=8))
@example(pairs_of([1, 2, 3, 4, 5], [0.9, 0.5, 0.0, 0.0, 0.0]))  # three unseen objects tie at 0
@example(pairs_of([5, 4, 3, 2, 1], [0.9, 0.5, 0.5, 0.1, 0.0]))  # a tie in the middle
@example(pairs_of([2, 1, 3, 5, 4], [0.3, 0.3, 0.3, 0.8, 0.8]))  # two tied groups
@example(pairs_of([1, 3, 2, 4, 5], [0.0, 0.0, 0.0, 0.0, 0.7]))
def test_tau_b_equals_scipy_on_random_tied_pairs(pairs: list[tuple[float, float]]) -> None:
    # The one scipy check of the one tau-b (study.scoring.kendall_tau_b, which
    # ranking_tau, ranking_taus and every caller use). Source: scipy.stats.kendalltau
    # (tau-b); small integer ranges force many ties, the examples are trials' tie patterns.
    x, y = np.array(pairs, float).T
    ours = kendall_tau_b(x, y)[0]
    theirs = kendalltau(x, y).statistic
    if np.isnan(theirs):
        assert np.isnan(ours)
    else:
        assert ours == pytest.approx(theirs, abs=1e-12)


def test_full_agreement_is_plus_one_and_reversal_minus_one() -> None:
    importance = np.array([[0.9, 0.7, 0.5, 0.3, 0.1]] * 2)
    ranks = np.array([[1, 2, 3, 4, 5], [5, 4, 3, 2, 1]], float)
    np.testing.assert_array_equal(ranking_taus(ranks, importance), [1.0, -1.0])


def test_constant_ground_truth_has_no_score() -> None:
    tau = ranking_taus(np.array([[1, 2, 3, 4, 5]], float), np.zeros((1, 5)))
    assert np.isnan(tau[0])
