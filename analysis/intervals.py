"""Within-subject confidence intervals of condition means (Cousineau-Morey).

The error bars of every condition figure. Between-participant CIs of each condition's
mean include the participants' differences in overall level, which a repeated-measures
design removes; so they say nothing about whether two conditions differ. The
Cousineau-Morey interval removes them first, and is the convention for within-subject
figures (Morey, 2008, Tutorials in Quantitative Methods for Psychology 4(2), 61-64).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

CI_LEVEL = 0.95


def morey_ci(wide: ArrayLike, level: float = CI_LEVEL) -> tuple[np.ndarray, np.ndarray]:
    """Condition means and the half-widths of their Cousineau-Morey within-subject CIs.

    ``wide`` has one row per participant and one column per condition (complete rows
    only; a row with a NaN is dropped).

    Notes
    -----
    Cousineau (2005) normalises each score by the participant's mean,
    :math:`y'_{ij} = y_{ij} - \\bar y_{i\\cdot} + \\bar y_{\\cdot\\cdot}`; Morey (2008)
    corrects the variance of the normalised scores by :math:`J / (J - 1)` for the
    :math:`J` conditions. The half-width of condition :math:`j` is

    .. math:: t_{1 - (1 - \\text{level})/2,\\, n - 1}
              \\sqrt{\\tfrac{J}{J - 1}}\\, \\frac{s'_j}{\\sqrt n}

    with :math:`s'_j` the SD (ddof 1) of the normalised scores of condition :math:`j`
    over the :math:`n` participants. The means are the plain condition means.

    >>> means, half = morey_ci([[1.0, 2.0], [3.0, 4.0], [5.0, 7.0]])
    >>> means.round(3).tolist(), half.round(3).tolist()
    ([3.0, 4.333], [1.014, 1.014])
    """
    scores = np.asarray(wide, dtype=float)
    if scores.ndim != 2:
        raise ValueError(f"morey_ci needs participants x conditions, got shape {scores.shape}")
    scores = scores[np.isfinite(scores).all(axis=1)]
    n, conditions = scores.shape
    if n < 2 or conditions < 2:
        nan = np.full(conditions, np.nan)
        return (scores.mean(axis=0) if n else nan), nan
    normalised = scores - scores.mean(axis=1, keepdims=True) + scores.mean()
    correction = np.sqrt(conditions / (conditions - 1))
    se = normalised.std(axis=0, ddof=1) / np.sqrt(n) * correction
    half = stats.t.ppf(0.5 + level / 2, n - 1) * se
    return scores.mean(axis=0), half
