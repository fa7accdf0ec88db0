"""Two-way repeated-measures ANOVA (XAI x Lidar) with partial eta squared.

:func:`rm_anova_two_way` runs pingouin's ``rm_anova`` on complete cases only,
after :func:`complete_cases` has listed every participant with an empty cell
(pingouin would drop them without a word), checks that the error df equals
N - 1, and cross-checks F against an independent computation: statsmodels'
``AnovaRM`` up to :data:`STATSMODELS_MAX_N` participants (its least-squares
fit grows with N squared), beyond that, for two-level factors, the closed
form F = N mean(d)^2 / var(d) of each effect's contrast score d.

Output columns, in order: ``effect``, ``df1`` (the effect's), ``df2`` (the
error's), ``F``, ``p``, ``np2`` (partial eta squared).

Notes
-----
Partial eta squared is ``SS_effect / (SS_effect + SS_error)``, which for each
row equals ``F df1 / (F df1 + df2)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.errors import AnalysisError

COLUMNS = ["effect", "df1", "df2", "F", "p", "np2"]
STATSMODELS_MAX_N = 100
LEVELS = {False: "absent", True: "present"}


@dataclass(frozen=True)
class AnovaResult:
    """An rmANOVA table, its N, the participants left out for empty cells, the cross-check.

    ``participants`` are the N complete participants analysed;
    ``crosscheck_max_abs_diff_f`` is the largest |F - F'| against the method
    named by ``crosscheck``.
    """

    dv: str
    table: pd.DataFrame
    n: int
    incomplete: pd.DataFrame
    crosscheck_max_abs_diff_f: float
    crosscheck: str = "statsmodels AnovaRM"
    participants: tuple[str, ...] = ()


def complete_cases(
    cells: pd.DataFrame,
    *,
    dv: str,
    subject: str,
    within: tuple[str, str],
    expected: Sequence[object] = (),
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Split cell means into complete participants and a report of the incomplete ones.

    Returns the rows of participants with a non-missing ``dv`` in every
    combination of the ``within`` levels present in the data, and a frame
    ``participant, missing_cells, n_missing`` for the others, including every
    ``expected`` participant who has no row at all.
    """
    present = cells.dropna(subset=[dv])
    levels = [sorted(cells[w].dropna().unique()) for w in within]
    participants = sorted(set(cells[subject].unique()) | set(expected), key=str)
    full = pd.MultiIndex.from_product([participants, *levels], names=[subject, *within])
    have = pd.Index(present.set_index([subject, *within]).index.unique())
    missing = full.difference(have).set_names([subject, *within])
    if len(missing) == 0:
        return present, pd.DataFrame(columns=["participant", "missing_cells", "n_missing"])
    report = (
        missing.to_frame(index=False)
        .assign(cell=lambda f: f[list(within)].astype(str).agg("/".join, axis=1))
        .groupby(subject)["cell"]
        .agg(missing_cells=lambda s: ", ".join(s), n_missing="size")
        .reset_index()
        .rename(columns={subject: "participant"})
    )
    return present[~present[subject].isin(report["participant"])], report


def rm_anova_two_way(
    cells: pd.DataFrame,
    *,
    dv: str,
    subject: str = "participant",
    within: tuple[str, str] = ("xai", "lidar"),
    labels: tuple[str, str] = ("XAI", "Lidar"),
    expected: Sequence[object] = (),
) -> AnovaResult:
    """Two-way rmANOVA of ``dv`` over ``within`` on one value per participant x cell.

    ``expected`` lists every participant who should be in the analysis; one
    without any row is reported among the incomplete ones, not lost.
    """
    import pingouin as pg

    complete, incomplete = complete_cases(
        cells, dv=dv, subject=subject, within=within, expected=expected
    )
    n = complete[subject].nunique()
    if n < 2:
        raise AnalysisError(
            f"{dv}: {n} participant(s) with every condition; an rmANOVA needs at least 2"
        )
    data = complete.assign(**{w: complete[w].map(LEVELS).fillna(complete[w]) for w in within})
    data = data[[subject, *within, dv]].astype({dv: float})
    aov = pg.rm_anova(data=data, dv=dv, within=list(within), subject=subject, effsize="np2")
    effect_names = {
        within[0]: labels[0],
        within[1]: labels[1],
        f"{within[0]} * {within[1]}": f"{labels[0]} × {labels[1]}",
    }
    table = pd.DataFrame(
        {
            "effect": aov["Source"].map(effect_names),
            "df1": aov["ddof1"].astype(int),
            "df2": aov["ddof2"].astype(int),
            "F": aov["F"].astype(float),
            "p": aov["p_unc"].astype(float),
            "np2": aov["np2"].astype(float),
        }
    )[COLUMNS]
    error_df = (table["df2"] / table["df1"]).to_numpy()
    if not np.all(error_df == n - 1):
        raise AnalysisError(
            f"{dv}: error df {table['df2'].tolist()} do not match N = {n} complete participants; "
            "the ANOVA dropped participants it should not have"
        )
    two_level = all(data[w].nunique() == 2 for w in within)
    if n > STATSMODELS_MAX_N and two_level:
        difference, method = _contrast_check(data, dv, subject, within, table), "contrast t^2"
    else:
        difference = _statsmodels_check(data, dv, subject, within, table)
        method = "statsmodels AnovaRM"
    analysed = tuple(sorted(str(p) for p in complete[subject].unique()))
    return AnovaResult(dv, table, n, incomplete, difference, method, analysed)


def _contrast_check(
    data: pd.DataFrame, dv: str, subject: str, within: tuple[str, str], table: pd.DataFrame
) -> float:
    """Largest |F(pingouin) - F(closed form)| for a 2 x 2 design (each effect a contrast)."""
    wide = data.pivot_table(index=subject, columns=list(within), values=dv).to_numpy(float)
    a = np.array([-1.0, -1.0, 1.0, 1.0])  # columns sorted: (a0,b0), (a0,b1), (a1,b0), (a1,b1)
    b = np.array([-1.0, 1.0, -1.0, 1.0])
    n = len(wide)
    closed = []
    for contrast in (a, b, a * b):
        d = wide @ contrast
        closed.append(n * d.mean() ** 2 / d.var(ddof=1))
    return float(np.max(np.abs(np.array(closed) - table["F"].to_numpy())))


def _statsmodels_check(
    data: pd.DataFrame, dv: str, subject: str, within: tuple[str, str], table: pd.DataFrame
) -> float:
    """Largest |F(pingouin) - F(statsmodels AnovaRM)| over the effects."""
    from statsmodels.stats.anova import AnovaRM

    fit = AnovaRM(data, dv, subject, within=list(within)).fit().anova_table
    return float(np.max(np.abs(fit["F Value"].to_numpy() - table["F"].to_numpy())))
