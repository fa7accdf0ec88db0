"""Rankings as ranks, and the participant x condition cells of the trial score.

A participant's answer is a ranking of the scenario's objects (rank 1 = most
important); the ground truth is the object importance at the halt. The score
is Kendall's tau-b between the negated ranks and the importance, so full
agreement is +1 and full reversal -1. A trial whose ground truth is constant
has no score (NaN).

The score itself is :func:`study.scoring.ranking_taus`, the one the live
session records. All functions work on every trial at once: rows of an
``(n_trials, n_objects)`` array, no Python loop over trials.

>>> import numpy as np
>>> ranks = ranks_from_rankings(np.array([["o2", "o1", "o3"]]), np.array([["o1", "o2", "o3"]]))
>>> ranks
array([[2., 1., 3.]])
>>> from study.scoring import ranking_taus
>>> ranking_taus(ranks, np.array([[0.2, 0.9, 0.1]]))
array([1.])
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from study.scoring import FloatArray


def ranks_from_rankings(rankings: ArrayLike, object_ids: ArrayLike) -> FloatArray:
    """Rank of each object (1 = listed first) from rankings of ids, aligned with ``object_ids``.

    Rows whose ranking is not a permutation of the row's object ids get NaN ranks.
    """
    ranking = np.asarray(rankings, dtype=object)
    ids = np.asarray(object_ids, dtype=object)
    if ranking.shape != ids.shape or ranking.ndim != 2:
        raise ValueError(f"rankings {ranking.shape} and object ids {ids.shape} must be (n, k)")
    matches = ids[:, :, None] == ranking[:, None, :]
    ranks = matches.argmax(axis=2).astype(float) + 1.0
    is_permutation = (matches.sum(axis=2) == 1).all(axis=1) & (matches.sum(axis=1) == 1).all(axis=1)
    ranks[~is_permutation] = np.nan
    return ranks


def cell_means(
    trials: pd.DataFrame, *, value: str = "tau", cells: tuple[str, ...] = ("condition",)
) -> pd.DataFrame:
    """Mean and count of ``value`` per participant x cell, NaN scores left out.

    Returns one row per participant x cell with columns ``participant``, the
    cell columns, ``xai``, ``lidar``, ``value`` (the mean) and ``n_trials``.
    """
    keys = ["participant", *cells, "xai", "lidar"]
    scored = trials.dropna(subset=[value])
    grouped = scored.groupby(keys, observed=True, sort=True)[value]
    return (
        grouped.agg(["mean", "size"])
        .rename(columns={"mean": value, "size": "n_trials"})
        .reset_index()
    )
