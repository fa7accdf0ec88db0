"""Sign-flip permutation tests of the rmANOVA effects, beside the F test.

In a 2 x 2 within design every effect of the rmANOVA is one contrast per
participant (:func:`analysis.robustness.contrast_scores`), and its F is the
square of the one-sample t of those scores. Under the null hypothesis that a
participant's contrast is as likely negative as positive, each of the 2^N
sign patterns is equally likely; the permutation p is the share of patterns
whose |sum| is at least the observed |sum|. It assumes symmetry, not
normality, so it is the check for skewed contrast scores (the ranking
interaction of the paper's design, whose F test and rank test disagree).

Notes
-----
Exact for N <= :data:`EXACT_MAX_N` by meeting in the middle: the 2^(N/2)
subset sums of each half of the scores are enumerated, one half sorted, and
for each sum of the other half ``searchsorted`` counts the partners that reach
the observed |sum| in either tail, so all 2^N patterns are counted in
O(2^(N/2) log 2^(N/2)) without listing them. Beyond that, a seeded Monte-Carlo
of :data:`MONTE_CARLO_FLIPS` random patterns (drawn in chunks) with
p = (hits + 1) / (B + 1) and its standard error sqrt(p (1 - p) / B).

The statistic is the sum (equivalently the mean) of the flipped scores: the
sum of squares is the same under every flip, so |t| and F are monotone in
|sum| and the test is the permutation test of the F (or t) statistic.
Two-sided, the same as ``scipy.stats.permutation_test(..., permutation_type=
"samples")`` on the paired cells (``tests/analysis/test_permutation.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from analysis.apa import ALPHA
from analysis.robustness import contrast_scores, wilcoxon_contrasts

EXACT_MAX_N = 30
"""Up to this many participants every sign pattern is counted (2 x 2^15 sums at most)."""
MONTE_CARLO_FLIPS = 200_000
"""Random sign patterns beyond :data:`EXACT_MAX_N`: the SE of p = .05 is then .0005."""
MONTE_CARLO_SEED = 20_240_823
CHUNK = 20_000
"""Random patterns drawn at once (a CHUNK x N matrix of signs)."""
RELATIVE_TOLERANCE = 1e-9
"""A flipped |sum| within this share of sum(|d|) of the observed one counts as reaching it:
sums of the same numbers in another order differ by rounding, and a tie must count."""


@dataclass(frozen=True)
class SignFlipResult:
    """The two-sided sign-flip p of one set of contrast scores.

    ``method`` is ``exact`` (``flips`` = 2^N patterns counted) or ``monte carlo``
    (``flips`` random patterns, ``se`` the Monte-Carlo standard error of ``p``; 0 when
    exact).
    """

    n: int
    statistic: float
    p: float
    se: float
    method: str
    flips: int


def sign_flip_test(
    scores: ArrayLike,
    *,
    exact_max_n: int = EXACT_MAX_N,
    flips: int = MONTE_CARLO_FLIPS,
    seed: int = MONTE_CARLO_SEED,
) -> SignFlipResult:
    """Two-sided sign-flip test of ``scores`` (one contrast per participant) against 0.

    >>> sign_flip_test([1.0, 2.0, 3.0]).p  # only all-positive and all-negative reach 6
    0.25
    >>> sign_flip_test([0.5, 0.5]).method
    'exact'
    """
    d = np.asarray(scores, float)
    d = d[np.isfinite(d)]
    n = len(d)
    if n == 0:
        return SignFlipResult(0, float("nan"), float("nan"), float("nan"), "not run", 0)
    observed = float(d.sum())
    threshold = abs(observed) - RELATIVE_TOLERANCE * float(np.abs(d).sum())
    if n <= exact_max_n:
        hits = _exact_hits(d, threshold)
        return SignFlipResult(n, observed, hits / 2.0**n, 0.0, "exact", 2**n)
    generator = np.random.default_rng(seed)
    counted = 0
    for start in range(0, flips, CHUNK):
        size = min(CHUNK, flips - start)
        signs = generator.integers(0, 2, size=(size, n), dtype=np.int8) * 2 - 1
        counted += int(np.count_nonzero(np.abs(signs @ d) >= threshold))
    p = (counted + 1) / (flips + 1)
    return SignFlipResult(n, observed, p, float(np.sqrt(p * (1 - p) / flips)), "monte carlo", flips)


def _subset_sums(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 2^k signed sums of ``values``, every sign pattern once."""
    sums = np.zeros(1)
    for value in values:
        sums = np.concatenate([sums + value, sums - value])
    return sums


def _exact_hits(d: NDArray[np.float64], threshold: float) -> int:
    """How many of the 2^N sign patterns have |sum| >= ``threshold``."""
    if threshold <= 0:  # every pattern reaches it (all scores 0, or rounding of them)
        return 2 ** len(d)
    half = len(d) // 2
    left = _subset_sums(d[:half])
    right = np.sort(_subset_sums(d[half:]))
    # left + right >= threshold, or left + right <= -threshold
    upper = len(right) - np.searchsorted(right, threshold - left, side="left")
    lower = np.searchsorted(right, -threshold - left, side="right")
    return int(upper.sum() + lower.sum())


SIGN_FLIP_COLUMNS = [
    "measure",
    "effect",
    "n",
    "F",
    "p_F",
    "p_perm",
    "p_perm_se",
    "method",
    "flips",
    "disagree",
    "n_negative",
    "n_positive",
    "shapiro_p",
    "p_signed_rank",
    "rank_disagrees",
]


def sign_flip_effects(
    wide: pd.DataFrame, measure: str, f: Sequence[float], p_f: Sequence[float]
) -> pd.DataFrame:
    """The sign-flip test of each effect's contrast scores beside its F test.

    ``wide`` holds the ANOVA's participants, one row each, columns ``(xai, lidar)``
    (:func:`analysis.robustness.wide_cells`); ``f`` and ``p_f`` are the rmANOVA's F and p
    of the effects XAI, Lidar, XAI x Lidar in that order. ``disagree`` is true where one
    test is significant at :data:`~analysis.apa.ALPHA` and the other is not.

    Beside them, what the two share and a rank test does not: the F and the sign-flip test
    ask whether the mean contrast is 0, the Wilcoxon signed-rank test
    (:func:`analysis.robustness.wilcoxon_contrasts`, ``p_signed_rank``) whether the typical
    participant's is; with skewed scores (``shapiro_p``, the Shapiro-Wilk test of
    normality; ``n_negative`` and ``n_positive`` contrasts) the answers can differ, and
    ``rank_disagrees`` marks where the signed-rank test and the F test fall on different
    sides of alpha.
    """
    ranks = wilcoxon_contrasts(wide, measure).set_index("effect")["p"]
    rows = []
    for (effect, scores), f_value, p_value in zip(
        contrast_scores(wide).items(), f, p_f, strict=True
    ):
        values = scores.to_numpy(float)
        result = sign_flip_test(values)
        p_rank = float(ranks[effect])
        rows.append(
            {
                "measure": measure,
                "effect": effect,
                "n": result.n,
                "F": float(f_value),
                "p_F": float(p_value),
                "p_perm": result.p,
                "p_perm_se": result.se,
                "method": result.method,
                "flips": result.flips,
                "disagree": _sides_differ(p_value, result.p),
                "n_negative": int((values < 0).sum()),
                "n_positive": int((values > 0).sum()),
                "shapiro_p": _shapiro_p(values),
                "p_signed_rank": p_rank,
                "rank_disagrees": _sides_differ(p_value, p_rank),
            }
        )
    return pd.DataFrame(rows, columns=SIGN_FLIP_COLUMNS)


def _sides_differ(p: float, q: float) -> bool:
    """One p below alpha and the other not (False if either is missing)."""
    return bool((p < ALPHA) != (q < ALPHA)) if np.isfinite(p) and np.isfinite(q) else False


def _shapiro_p(values: NDArray[np.float64]) -> float:
    """Shapiro-Wilk's p (NaN below 3 scores or when they are all equal)."""
    if len(values) < 3 or np.ptp(values) == 0:
        return float("nan")
    return float(stats.shapiro(values).pvalue)


__all__ = [
    "EXACT_MAX_N",
    "SIGN_FLIP_COLUMNS",
    "SignFlipResult",
    "sign_flip_effects",
    "sign_flip_test",
]
