"""The trial score against scipy (SPEC 6) and the vectorised analysis score."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from analysis.ranking import ranking_tau as table_tau
from study.scoring import ranking_tau, ranks_of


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
        expected = stats.kendalltau(importance, -ranks).statistic  # scipy's tau-b
        assert ranking_tau(ranks, importance) == pytest.approx(expected)
        assert table_tau(ranks[None, :], importance[None, :])[0] == pytest.approx(expected)
