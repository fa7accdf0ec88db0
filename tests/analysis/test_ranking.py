"""The rank bookkeeping and the participant x condition cells (the score: tests/test_scoring.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.ranking import cell_means, ranks_from_rankings

IDS = np.array(["o1", "o2", "o3", "o4", "o5"], dtype=object)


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
