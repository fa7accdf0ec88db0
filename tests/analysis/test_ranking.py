"""Kendall's tau-b per trial against scipy, with ties, and the rank bookkeeping."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import kendalltau

from analysis.ranking import cell_means, kendall_tau_b, ranking_tau, ranks_from_rankings

IDS = np.array(["o1", "o2", "o3", "o4", "o5"], dtype=object)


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
    np.testing.assert_allclose(ranking_tau(ranks, importance), expected, rtol=1e-12)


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
    np.testing.assert_array_equal(ranking_tau(ranks, importance), [1.0, -1.0])


def test_constant_ground_truth_has_no_score() -> None:
    tau = ranking_tau(np.array([[1, 2, 3, 4, 5]], float), np.zeros((1, 5)))
    assert np.isnan(tau[0])


def test_ranks_follow_the_object_order() -> None:
    rankings = np.array([["o3", "o1", "o5", "o2", "o4"]], dtype=object)
    np.testing.assert_array_equal(ranks_from_rankings(rankings, IDS[None, :]), [[2, 4, 1, 5, 3]])


def test_a_ranking_that_is_not_a_permutation_gets_nan_ranks() -> None:
    rankings = np.array(
        [["o1", "o1", "o3", "o4", "o5"], ["o1", "o2", "o3", "o4", "o9"]], dtype=object
    )
    ranks = ranks_from_rankings(rankings, np.tile(IDS, (2, 1)))
    assert np.isnan(ranks).all()


def test_cell_means_average_per_participant_and_condition_without_nan() -> None:
    trials = pd.DataFrame(
        {
            "participant": ["P001"] * 4,
            "condition": ["XAI", "XAI", "XAI", "None"],
            "xai": [True, True, True, False],
            "lidar": [False] * 4,
            "tau": [0.2, 0.6, np.nan, 0.1],
        }
    )
    cells = cell_means(trials)
    assert cells.set_index("condition")["tau"].to_dict() == pytest.approx({"None": 0.1, "XAI": 0.4})
    assert cells.set_index("condition")["n_trials"].to_dict() == {"None": 1, "XAI": 2}
