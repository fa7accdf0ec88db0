"""The analyses a reviewer asks for beside the paper's rmANOVAs (docs/analysis.md).

Pure functions on the cell and trial frames of :mod:`analysis.pipeline`:

- :func:`holm`: Holm-adjusted p values of one family (each table is a family);
- :func:`simple_effects`: paired t tests of each factor within each level of
  the other (mean difference, t, df, p, Holm p, dz, 95% CI of the difference),
  run when the interaction is significant;
- :func:`mean_ci`: the t-based 95% CI of a mean across participants;
- :func:`wilcoxon_contrasts`: the Wilcoxon signed-rank test of each effect's
  per-participant contrast score (ordinal robustness for single Likert items);
- the trial-level linear mixed model is :mod:`analysis.mixed`'s.

Contrast scores of a participant (cells ``(xai, lidar)``): XAI = mean of the
two XAI cells minus the mean of the two without; Lidar likewise; XAI x Lidar =
(XAI effect with lidar) - (XAI effect without lidar). Their signs say the
direction: positive means higher with XAI, with Lidar, or a larger XAI effect
with Lidar.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from analysis.errors import AnalysisError

CI_LEVEL = 0.95
EXACT_MAX_N = 50
"""Wilcoxon p is exact up to this many pairs without ties or zeros, else the normal
approximation with tie correction (scipy's permutation fallback is slow and random)."""

SIMPLE_EFFECT_COLUMNS = [
    "effect",
    "at",
    "n",
    "mean_difference",
    "t",
    "df",
    "p",
    "p_holm",
    "dz",
    "ci95_low",
    "ci95_high",
]
WILCOXON_COLUMNS = ["measure", "effect", "n", "n_nonzero", "W", "p", "p_holm", "rank_biserial"]


def holm(p: ArrayLike) -> NDArray[np.float64]:
    """Holm's step-down adjusted p values (NaN stays NaN and is not counted in the family)."""
    values = np.asarray(p, float)
    adjusted = np.full_like(values, np.nan)
    finite = np.flatnonzero(np.isfinite(values))
    m = len(finite)
    if m == 0:
        return adjusted
    order = finite[np.argsort(values[finite], kind="stable")]
    stepped = np.maximum.accumulate((m - np.arange(m)) * values[order])
    adjusted[order] = np.minimum(stepped, 1.0)
    return adjusted


def mean_ci(values: ArrayLike, level: float = CI_LEVEL) -> tuple[float, float]:
    """The t-based CI of the mean: M +- t(1 - (1 - level)/2; n - 1) SD / sqrt(n)."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return float("nan"), float("nan")
    half = stats.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x))
    return float(x.mean() - half), float(x.mean() + half)


def wide_cells(
    cells: pd.DataFrame, value: str, participants: Sequence[str] | None = None
) -> pd.DataFrame:
    """One row per participant, columns ``(xai, lidar)`` of ``value``; complete rows only."""
    data = cells if participants is None else cells[cells["participant"].isin(participants)]
    wide = data.pivot_table(index="participant", columns=["xai", "lidar"], values=value)
    cols = pd.MultiIndex.from_product([[False, True], [False, True]], names=["xai", "lidar"])
    return wide.reindex(columns=cols).dropna()


def contrast_scores(wide: pd.DataFrame) -> dict[str, pd.Series]:
    """Each participant's XAI, Lidar and XAI x Lidar contrast score (module docstring)."""
    ff, ft = wide[(False, False)], wide[(False, True)]
    tf, tt = wide[(True, False)], wide[(True, True)]
    return {
        "XAI": (tf + tt) / 2 - (ff + ft) / 2,
        "Lidar": (ft + tt) / 2 - (ff + tf) / 2,
        "XAI × Lidar": (tt - ft) - (tf - ff),
    }


def paired_t(x: ArrayLike, y: ArrayLike) -> dict[str, float]:
    """Paired t of x - y: n, mean difference, t, df, p (two-sided), dz, 95% CI of the difference."""
    d = np.asarray(x, float) - np.asarray(y, float)
    n = len(d)
    if n < 2:
        raise AnalysisError(f"a paired t test needs at least 2 pairs, got {n}")
    sd = d.std(ddof=1)
    # every difference equal (tiny pilots, Likert ties): t and dz undefined, reported as NaN
    t = d.mean() / (sd / np.sqrt(n)) if sd > 0 else float("nan")
    low, high = mean_ci(d)
    return {
        "n": n,
        "mean_difference": float(d.mean()),
        "t": float(t),
        "df": n - 1,
        "p": float(2 * stats.t.sf(abs(t), n - 1)) if sd > 0 else float("nan"),
        "dz": float(d.mean() / sd) if sd > 0 else float("nan"),
        "ci95_low": low,
        "ci95_high": high,
    }


def simple_effects(wide: pd.DataFrame, labels: tuple[str, str] = ("XAI", "Lidar")) -> pd.DataFrame:
    """XAI at each Lidar level and Lidar at each XAI level: paired t, dz, CI, Holm over the four."""
    rows = []
    for lidar in (False, True):
        rows.append(
            {
                "effect": labels[0],
                "at": f"{labels[1]} {'present' if lidar else 'absent'}",
                **paired_t(wide[(True, lidar)], wide[(False, lidar)]),
            }
        )
    for xai in (False, True):
        rows.append(
            {
                "effect": labels[1],
                "at": f"{labels[0]} {'present' if xai else 'absent'}",
                **paired_t(wide[(xai, True)], wide[(xai, False)]),
            }
        )
    table = pd.DataFrame(rows)
    table["p_holm"] = holm(table["p"])
    return table[SIMPLE_EFFECT_COLUMNS]


def wilcoxon_contrasts(wide: pd.DataFrame, measure: str) -> pd.DataFrame:
    """Wilcoxon signed-rank test of each contrast score against 0 (zeros dropped, Holm over 3).

    ``rank_biserial`` is the matched-pairs rank-biserial correlation
    (sum of positive ranks - sum of negative ranks) / sum of all ranks.
    """
    rows = []
    for effect, d in contrast_scores(wide).items():
        values = d.to_numpy(float)
        nonzero = values[values != 0]
        if len(nonzero) == 0:
            w, p, r = float("nan"), 1.0, 0.0
        else:
            clean = len(np.unique(np.abs(values))) == len(values) and len(nonzero) == len(values)
            method = "exact" if clean and len(values) <= EXACT_MAX_N else "approx"
            result = stats.wilcoxon(values, zero_method="wilcox", method=method)
            ranks = stats.rankdata(np.abs(nonzero))
            r = float((ranks[nonzero > 0].sum() - ranks[nonzero < 0].sum()) / ranks.sum())
            w, p = float(result.statistic), float(result.pvalue)
        rows.append(
            {
                "measure": measure,
                "effect": effect,
                "n": len(values),
                "n_nonzero": len(nonzero),
                "W": w,
                "p": p,
                "rank_biserial": r,
            }
        )
    table = pd.DataFrame(rows)
    table["p_holm"] = holm(table["p"])
    return table[WILCOXON_COLUMNS]
