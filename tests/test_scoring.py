"""The trial score against scipy (SPEC 6): one trial and whole tables of trials."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import kendalltau

from study.scoring import kendall_tau_b, ranking_tau, ranking_taus, ranks_of


def test_ranks_follow_the_object_order():
    assert ranks_of(["o3", "o1", "o2"], ["o1", "o2", "o3"]) == [2, 3, 1]


def test_tau_b_with_ties_in_the_ground_truth_equals_scipy_and_the_table_score():
    rng = np.random.default_rng(0)
    for _ in range(50):
        importance = rng.choice([0.0, 0.2, 0.5, 0.9], size=5)
        ranks = rng.permutation(5) + 1
        if np.ptp(importance) == 0:
            assert math.isnan(ranking_tau(ranks, importance))
            continue
        expected = kendalltau(importance, -ranks).statistic  # scipy's tau-b
        assert ranking_tau(ranks, importance) == pytest.approx(expected)
        assert ranking_taus(ranks[None, :], importance[None, :])[0] == pytest.approx(expected)


def test_tau_b_equals_scipy_on_hand_built_rankings_with_ties() -> None:
    # Source: scipy.stats.kendalltau (variant="b"), computed trial by trial.
    ranks = np.array([[1, 2, 3, 4, 5], [5, 4, 3, 2, 1], [2, 1, 3, 5, 4], [1, 3, 2, 4, 5]], float)
    importance = np.array(
        [
            [0.9, 0.5, 0.0, 0.0, 0.0],  # three unseen objects tie at zero
            [0.9, 0.5, 0.5, 0.1, 0.0],  # a tie in the middle
            [0.3, 0.3, 0.3, 0.8, 0.8],  # two tied groups
            [0.0, 0.0, 0.0, 0.0, 0.7],
        ]
    )
    expected = [kendalltau(-r, g).statistic for r, g in zip(ranks, importance, strict=True)]
    np.testing.assert_allclose(ranking_taus(ranks, importance), expected, rtol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3)), min_size=2, max_size=8))
def test_tau_b_equals_scipy_on_random_tied_pairs(pairs: list[tuple[int, int]]) -> None:
    # Source: scipy.stats.kendalltau; small integer ranges force many ties.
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
