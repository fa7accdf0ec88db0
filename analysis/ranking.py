"""Ranking score: Kendall's tau-b per trial, and the participant x condition cells.

A participant's answer is a ranking of the scenario's objects (rank 1 = most
important); the ground truth is the object importance at the halt. The score
is Kendall's tau-b between the negated ranks and the importance, so full
agreement is +1 and full reversal -1. A trial whose ground truth is constant
has no score (NaN).

All functions work on every trial at once: rows of an ``(n_trials, n_objects)``
array, no Python loop over trials.

>>> import numpy as np
>>> ranks = ranks_from_rankings(np.array([["o2", "o1", "o3"]]), np.array([["o1", "o2", "o3"]]))
>>> ranks
array([[2., 1., 3.]])
>>> ranking_tau(ranks, np.array([[0.2, 0.9, 0.1]]))
array([1.])
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def kendall_tau_b(x: ArrayLike, y: ArrayLike) -> FloatArray:
    """Kendall's tau-b between ``x[i]`` and ``y[i]`` for every row ``i``.

    Parameters
    ----------
    x, y
        Arrays of shape ``(n, k)`` (or ``(k,)`` for a single pair of rows).

    Returns
    -------
    numpy.ndarray
        Shape ``(n,)``; NaN where ``x[i]`` or ``y[i]`` is constant.

    Notes
    -----
    With ``sx = sign(x_a - x_b)`` and ``sy = sign(y_a - y_b)`` over the pairs
    ``a < b``, ``tau_b = sum(sx sy) / sqrt(sum(sx^2) sum(sy^2))``: the numerator
    is concordant minus discordant pairs, and ``sum(sx^2) = n0 - n1`` counts the
    pairs not tied in ``x`` (scipy.stats.kendalltau's tau-b, same ties rule).
    """
    xa, ya = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    if xa.shape != ya.shape:
        raise ValueError(f"x and y must have the same shape, got {xa.shape} and {ya.shape}")
    a, b = np.triu_indices(xa.shape[1], k=1)
    sx = np.sign(xa[:, a] - xa[:, b])
    sy = np.sign(ya[:, a] - ya[:, b])
    denominator = np.sqrt((sx * sx).sum(axis=1) * (sy * sy).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = (sx * sy).sum(axis=1) / denominator
    tau[denominator == 0] = np.nan
    return tau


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


def ranking_tau(ranks: ArrayLike, importance: ArrayLike) -> FloatArray:
    """The trial score: tau-b of the negated ranks and the importance (agreement = +1)."""
    return kendall_tau_b(-np.asarray(ranks, float), importance)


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
