"""The trial score (docs/xai.md): Kendall's tau-b of a ranking against the ground truth.

One definition for the live session, the simulated participants, the XAI
stability checks and the analysis: :func:`kendall_tau_b` works on every row of
two arrays at once (the analysis scores whole trial tables with
:func:`ranking_taus`), and :func:`ranking_tau` is the same score for one trial.
The tests pin it to ``scipy.stats.kendalltau`` (tau-b, with ties).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def ranks_of(ranking: Sequence[str], object_ids: Sequence[str]) -> list[int]:
    """Each object's rank (1 = most important) in ``object_ids`` order, from a ranking."""
    position = {obj: rank for rank, obj in enumerate(ranking, start=1)}
    return [position[obj] for obj in object_ids]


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

    >>> kendall_tau_b([1, 2, 3], [1, 3, 2])
    array([0.33333333])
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


def ranking_taus(ranks: ArrayLike, importance: ArrayLike) -> FloatArray:
    """The trial score of every row: tau-b of the negated ranks and the importance.

    ``ranks`` (1 = most important) and ``importance`` are ``(n_trials, n_objects)``;
    full agreement is +1, full reversal -1, and a constant importance (no
    ground-truth order) gives NaN, which is reported, never imputed.
    """
    return kendall_tau_b(-np.asarray(ranks, float), importance)


def ranking_tau(ranks: ArrayLike, importance: ArrayLike) -> float:
    """The trial score of one trial (:func:`ranking_taus` of a single row).

    >>> ranking_tau([1, 2, 3], [0.9, 0.5, 0.1])
    1.0
    """
    return float(ranking_taus(ranks, importance)[0])
