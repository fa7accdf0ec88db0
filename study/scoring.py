"""The trial score (SPEC 6): Kendall's tau-b of a ranking against the ground truth.

One scalar definition for the live session and the simulated participants;
the analysis scores whole tables at once with the vectorised
``analysis.ranking.ranking_tau``, which its tests pin to this one's source,
``scipy.stats.kendalltau``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats


def ranks_of(ranking: Sequence[str], object_ids: Sequence[str]) -> list[int]:
    """Each object's rank (1 = most important) in ``object_ids`` order, from a ranking."""
    position = {obj: rank for rank, obj in enumerate(ranking, start=1)}
    return [position[obj] for obj in object_ids]


def ranking_tau(ranks: ArrayLike, importance: ArrayLike) -> float:
    """Kendall's tau-b of a participant's ranks (1 = most important) against importance.

    The sign is chosen so that full agreement is +1; a constant importance
    (no ground-truth order) gives NaN, which is reported, never imputed.

    >>> ranking_tau([1, 2, 3], [0.9, 0.5, 0.1])
    1.0
    """
    importance = np.asarray(importance, dtype=float)
    if np.ptp(importance) == 0:
        return math.nan
    result = stats.kendalltau(-np.asarray(ranks, dtype=float), importance, variant="b")
    return float(result.statistic)
