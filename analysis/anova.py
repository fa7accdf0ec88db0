"""Two-way repeated-measures ANOVA (XAI x Lidar) with partial eta squared.

:func:`rm_anova_two_way` runs pingouin's ``rm_anova`` on complete cases only,
after :func:`complete_cases` has listed every participant with an empty cell
(pingouin would drop them without a word), checks that the error df equals
N - 1, and cross-checks F against an independent computation: statsmodels'
``AnovaRM`` up to :data:`STATSMODELS_MAX_N` participants (its least-squares
fit grows with N squared), beyond that, for two-level factors, the closed
form F = N mean(d)^2 / var(d) of each effect's contrast score d.

Output columns, in order: ``effect``, ``df1`` (the effect's), ``df2`` (the
error's), ``F``, ``p``, ``np2`` (partial eta squared), ``np2_ci90_low`` and
``np2_ci90_high`` (its 90 % confidence interval by noncentral-F inversion,
:func:`partial_eta_squared_ci`).

With fewer than two complete participants the ANOVA cannot run:
:func:`rm_anova_two_way` raises :class:`~analysis.errors.TooFewParticipantsError`
naming who lacks which cell, and :meth:`AnovaResult.not_run` stands in for the
table (every statistic NaN) so a pilot still gets everything else.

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
from scipy import optimize, stats

from analysis.errors import AnalysisError, DataError, TooFewParticipantsError

COLUMNS = ["effect", "df1", "df2", "F", "p", "np2", "np2_ci90_low", "np2_ci90_high"]
EFFECT_CI_LEVEL = 0.90
"""Partial eta squared gets a 90 % CI: it matches the one-sided F test at alpha = .05."""
MIN_COMPLETE_PARTICIPANTS = 2
"""An rmANOVA needs this many participants with every cell (``xvr analyze`` and ``xvr power``)."""
MAX_NONCENTRALITY = 1e10
"""The largest noncentrality the ηp² interval searches: scipy's noncentral F is NaN beyond
about 10^11."""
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
    not_run_reason: str = ""

    @property
    def ran(self) -> bool:
        return not self.not_run_reason

    @classmethod
    def not_run(
        cls,
        dv: str,
        labels: tuple[str, str],
        n: int,
        incomplete: pd.DataFrame,
        reason: str,
        participants: tuple[str, ...] = (),
    ) -> AnovaResult:
        """A stand-in for an ANOVA that could not run: its rows with every statistic NaN."""
        table = pd.DataFrame({"effect": _effect_labels(labels)})
        for column in COLUMNS[1:]:
            table[column] = np.nan
        return cls(dv, table, n, incomplete, float("nan"), "not run", participants, reason)


def _effect_labels(labels: tuple[str, str]) -> list[str]:
    return [labels[0], labels[1], f"{labels[0]} × {labels[1]}"]


def partial_eta_squared_ci(
    f: float, df1: float, df2: float, level: float = EFFECT_CI_LEVEL
) -> tuple[float, float]:
    """Confidence interval of partial eta squared by inverting the noncentral F (Steiger 2004).

    The bounds of the noncentrality lambda solve ``P(F <= f | lambda) = (1 +- level) / 2``
    and map to ``lambda / (lambda + df1 + df2 + 1)``, as R's ``effectsize::F_to_eta2``
    and MBESS do. A bound whose equation has no solution above 0 is 0; one beyond
    :data:`MAX_NONCENTRALITY` (an F of 10^14 from two participants whose differences are
    equal) is reported at that cap, an ηp² that prints as 1.00.
    """
    if not np.isfinite(f):
        return float("nan"), float("nan")

    def cdf(noncentrality: float) -> float:
        # scipy's ncf is wrong at exactly nc = 0 (it returns -0.95); the central F is exact there
        if noncentrality == 0.0:
            return float(stats.f.cdf(f, df1, df2))
        return float(stats.ncf.cdf(f, df1, df2, noncentrality))

    def bound(target: float) -> float:
        if cdf(0.0) <= target:
            return 0.0
        high = min(max(10.0, 4.0 * f * df1), MAX_NONCENTRALITY)
        while cdf(high) > target:
            if high >= MAX_NONCENTRALITY:
                return MAX_NONCENTRALITY
            high = min(2.0 * high, MAX_NONCENTRALITY)
        return float(optimize.brentq(lambda nc: cdf(nc) - target, 0.0, high, xtol=1e-12))

    tail = (1.0 - level) / 2.0
    low, high = bound(1.0 - tail), bound(tail)
    total = df1 + df2 + 1.0
    return low / (low + total), high / (high + total)


def complete_cases(
    cells: pd.DataFrame,
    *,
    dv: str,
    subject: str,
    within: tuple[str, str],
    expected: Sequence[object] = (),
    levels: tuple[Sequence[object], Sequence[object]] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Split cell means into complete participants and a report of the incomplete ones.

    Returns the rows of participants with a non-missing ``dv`` in every
    combination of the ``within`` levels (``levels``, by default those present
    in the data), and a frame ``participant, missing_cells, n_missing`` for the
    others, including every ``expected`` participant who has no row at all.
    Pass the design's ``levels`` so that a pilot whose data has only some
    conditions is not taken for complete.
    """
    present = cells.dropna(subset=[dv])
    if levels is None:
        levels = (
            sorted(cells[within[0]].dropna().unique()),
            sorted(cells[within[1]].dropna().unique()),
        )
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
    levels: tuple[Sequence[object], Sequence[object]] | None = None,
) -> AnovaResult:
    """Two-way rmANOVA of ``dv`` over ``within`` on one value per participant x cell.

    ``expected`` lists every participant who should be in the analysis; one
    without any row is reported among the incomplete ones, not lost.
    ``levels`` are the design's levels of each factor (default: those in the data).
    Two rows for one participant x cell raise :class:`~analysis.errors.DataError`
    naming them; fewer than 2 complete participants raise
    :class:`~analysis.errors.TooFewParticipantsError`.
    """
    import pingouin as pg

    _refuse_duplicated_cells(cells, dv, subject, within)
    complete, incomplete = complete_cases(
        cells, dv=dv, subject=subject, within=within, expected=expected, levels=levels
    )
    n = complete[subject].nunique()
    if n < MIN_COMPLETE_PARTICIPANTS:
        lacking = "; ".join(
            f"{p} lacks {m}" for p, m in incomplete[["participant", "missing_cells"]].to_numpy()
        )
        raise TooFewParticipantsError(
            f"{dv}: {n} participant(s) with every condition"
            + (f" ({lacking})" if lacking else "")
            + f"; the rmANOVA needs at least {MIN_COMPLETE_PARTICIPANTS} complete participants",
            n=n,
            incomplete=incomplete,
        )
    data = complete.assign(**{w: complete[w].map(LEVELS).fillna(complete[w]) for w in within})
    data = data[[subject, *within, dv]].astype({dv: float})
    aov = pg.rm_anova(data=data, dv=dv, within=list(within), subject=subject, effsize="np2")
    effect_names = dict(
        zip(
            [within[0], within[1], f"{within[0]} * {within[1]}"],
            _effect_labels(labels),
            strict=True,
        )
    )
    table = pd.DataFrame(
        {
            "effect": aov["Source"].map(effect_names),
            "df1": aov["ddof1"].astype(int),
            "df2": aov["ddof2"].astype(int),
            "F": aov["F"].astype(float),
            "p": aov["p_unc"].astype(float),
            "np2": aov["np2"].astype(float),
        }
    )
    bounds = [
        partial_eta_squared_ci(f, d1, d2)
        for f, d1, d2 in table[["F", "df1", "df2"]].to_numpy(float)
    ]
    table["np2_ci90_low"] = [b[0] for b in bounds]
    table["np2_ci90_high"] = [b[1] for b in bounds]
    table = table[COLUMNS]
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


def _refuse_duplicated_cells(
    cells: pd.DataFrame, dv: str, subject: str, within: tuple[str, str]
) -> None:
    """One value per participant x cell, or a :class:`DataError` naming the repeated rows."""
    keys = [subject, *within]
    twice = cells[cells.duplicated(keys, keep=False)]
    if twice.empty:
        return
    groups = [(key, list(rows.index)) for key, rows in twice.groupby(keys, sort=True)]
    shown = [
        f"{key[0]} {within[0]}={key[1]} {within[1]}={key[2]} "
        f"(rows {', '.join(str(i) for i in rows)})"
        for key, rows in groups[:5]
    ]
    more = f" and {len(groups) - 5} more" if len(groups) > 5 else ""
    raise DataError(
        f"{dv}: {len(groups)} participant x cell(s) have more than one row: "
        + "; ".join(shown)
        + more
        + "; an rmANOVA takes one value per participant and cell: average them first or "
        "remove the extra rows"
    )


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

    with np.errstate(divide="ignore", invalid="ignore"):  # no error variance: F is inf
        fit = AnovaRM(data, dv, subject, within=list(within)).fit().anova_table
    return float(np.max(np.abs(fit["F Value"].to_numpy() - table["F"].to_numpy())))
