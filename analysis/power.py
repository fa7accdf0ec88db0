"""Power of the 2 x 2 within design (XAI x Lidar): analytic, and by Monte-Carlo simulation.

Each effect of a 2 x 2 within design has one df and is a contrast ``c`` of the
four condition means (cells in the order None, XAI, Lidar, XAI+Lidar, i.e.
(xai, lidar) = (0,0), (1,0), (0,1), (1,1)). Its rmANOVA F equals the squared
one-sample t of the per-participant contrast score ``c . y``, so with
condition means ``mu`` and covariance ``Sigma`` of a participant's four cell
values, F follows a noncentral F(1, N - 1) with noncentrality

    lambda = N (c . mu)^2 / (c' Sigma c),

which is what Superpower's exact method computes (it builds a data set with
exactly these means and covariance and takes lambda = F df1). Power is
``P(F > F_crit(1 - alpha; 1, N - 1) | lambda)``, computed as the two-sided
noncentral t probability ``P(|T| > t_crit | delta = sqrt(lambda))`` (F(1, df)
is T squared): scipy's ``ncf.sf`` returns -0.95 at exactly ``lambda = 0``
(scipy 1.16), the noncentral t form is right there (power = alpha). Its lower
tail is taken as ``P(T > t_crit | -delta)``: scipy's ``nct.cdf`` far out in that
tail is NaN (at N = 34 for dz = 1.4), its ``sf`` is not.

:func:`required_n` finds the smallest N exactly (power rises with N for a
nonzero effect) up to :data:`MAX_N`; :func:`smallest_n` only looks along a grid of N.

The Monte-Carlo check draws participants from N(mu, Sigma) and counts
significant rmANOVA F's computed the same contrast way (equal to
:func:`analysis.anova.rm_anova_two_way`, which a test pins).

>>> effects = EffectSizes.from_summary([0.40, 0.50, 0.40, 0.55], sd=0.15, r=0.5)
>>> round(float(analytic_power(effects, [10]).query("effect == 'XAI'")["power"].iloc[0]), 3)
0.911
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from analysis.anova import MIN_COMPLETE_PARTICIPANTS
from analysis.errors import AnalysisError

CELLS = ((False, False), (True, False), (False, True), (True, True))
"""(xai, lidar) of the four cells, in the order of ``EffectSizes.means``."""

MAX_N = 1_000
"""The largest N the exact search tries: beyond it a lab study is not planned, so the power
is reported as not reached by this N."""
MIN_CONTRAST_VARIANCE = 1e-12
"""A contrast whose variance across participants is below this share of its squared mean
(or exactly 0) has no standardised effect size."""

CONTRASTS: dict[str, NDArray[np.float64]] = {
    "XAI": np.array([-1.0, 1.0, -1.0, 1.0]) / 2,
    "Lidar": np.array([-1.0, -1.0, 1.0, 1.0]) / 2,
    "XAI × Lidar": np.array([1.0, -1.0, -1.0, 1.0]) / 2,
}


@dataclass(frozen=True)
class EffectSizes:
    """Cell means (None, XAI, Lidar, XAI+Lidar) and their 4 x 4 covariance across participants."""

    means: NDArray[np.float64]
    covariance: NDArray[np.float64]
    source: str

    def __post_init__(self) -> None:
        if self.means.shape != (4,) or self.covariance.shape != (4, 4):
            raise AnalysisError("effect sizes need 4 cell means and a 4 x 4 covariance")
        if np.any(np.linalg.eigvalsh(self.covariance) < -1e-12):
            raise AnalysisError("the covariance of the cells must be positive semi-definite")

    @classmethod
    def from_summary(cls, means: Sequence[float], *, sd: float, r: float) -> EffectSizes:
        """Means with a common SD and a common correlation between cells (Superpower's inputs)."""
        if sd <= 0 or not -1 / 3 <= r < 1:
            raise AnalysisError(
                f"need sd > 0 and -1/3 <= r < 1 (at r = 1 no contrast varies), got sd={sd}, r={r}"
            )
        covariance = sd**2 * (np.full((4, 4), r) + (1 - r) * np.eye(4))
        return cls(np.asarray(means, float), covariance, f"means {list(means)}, SD {sd}, r {r}")

    @classmethod
    def from_cells(cls, cells: pd.DataFrame, value: str, source: str) -> EffectSizes:
        """Estimate means and covariance from one value per participant x (xai, lidar) cell."""
        wide = cells.pivot_table(index="participant", columns=["xai", "lidar"], values=value)
        wide = wide.reindex(columns=pd.MultiIndex.from_tuples(CELLS)).dropna()
        if len(wide) < MIN_COMPLETE_PARTICIPANTS:
            raise AnalysisError(
                f"{source}: {len(wide)} participant(s) with every condition; power needs at "
                f"least {MIN_COMPLETE_PARTICIPANTS}, as the rmANOVA does"
            )
        data = wide.to_numpy(float)
        for name, c in CONTRASTS.items():
            scores = data @ c
            if scores.var() <= MIN_CONTRAST_VARIANCE * max(scores.mean() ** 2, 1e-300):
                raise AnalysisError(
                    f"{source}: the {len(data)} participants' {name} contrasts are all "
                    f"{scores.mean():.3g}, so its effect size dz (mean / SD) is undefined"
                )
        return cls(data.mean(axis=0), np.cov(data, rowvar=False), f"{source} (N = {len(data)})")

    def dz(self) -> dict[str, float]:
        """Standardised effect of each contrast: (c . mu) / sqrt(c' Sigma c)."""
        return {
            name: float(c @ self.means / np.sqrt(c @ self.covariance @ c))
            for name, c in CONTRASTS.items()
        }


def analytic_power(effects: EffectSizes, ns: Sequence[int], alpha: float = 0.05) -> pd.DataFrame:
    """Exact power of each effect for each N: columns effect, n, dz, lambda, power."""
    rows = []
    for name, dz in effects.dz().items():
        for n in ns:
            if n < 2:
                raise AnalysisError(f"N = {n}: an rmANOVA needs at least 2 participants")
            noncentrality = n * dz**2
            power = contrast_power(dz, n, alpha)
            rows.append({"effect": name, "n": n, "dz": dz, "lambda": noncentrality, "power": power})
    return pd.DataFrame(rows)


def contrast_power(dz: float, n: int, alpha: float = 0.05) -> float:
    """Power of the 1-df rmANOVA F (= paired t squared) for effect dz with N participants."""
    df = n - 1
    critical = stats.t.ppf(1 - alpha / 2, df)
    delta = np.sqrt(n) * abs(dz)
    return float(stats.nct.sf(critical, df, delta) + stats.nct.sf(critical, df, -delta))


def required_n(dz: float, target: float, alpha: float = 0.05, max_n: int = MAX_N) -> int | None:
    """The smallest N (>= 2) whose power reaches ``target``; None if dz = 0 or beyond ``max_n``.

    Power increases with N for dz != 0, so a doubling search brackets N and a
    bisection finds it exactly.
    """
    if dz == 0 or not np.isfinite(dz) or target <= alpha:
        return 2 if target <= alpha else None
    if contrast_power(dz, 2, alpha) >= target:
        return 2
    low, high = 2, 4
    while contrast_power(dz, high, alpha) < target:
        if high >= max_n:
            return None
        low, high = high, min(2 * high, max_n)
    while high - low > 1:
        middle = (low + high) // 2
        if contrast_power(dz, middle, alpha) >= target:
            high = middle
        else:
            low = middle
    return high


def contrast_f(samples: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """rmANOVA F of each effect for data sets of shape (..., N, 4): F = N mean(d)^2 / var(d)."""
    n = samples.shape[-2]
    result = {}
    for name, c in CONTRASTS.items():
        d = samples @ c
        result[name] = n * d.mean(axis=-1) ** 2 / d.var(axis=-1, ddof=1)
    return result


def simulated_power(
    effects: EffectSizes,
    ns: Sequence[int],
    *,
    simulations: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> pd.DataFrame:
    """Monte-Carlo power: share of ``simulations`` data sets with p < alpha, and its SE."""
    rng = np.random.default_rng(seed)
    rows = []
    for n in ns:
        samples = rng.multivariate_normal(effects.means, effects.covariance, (simulations, n))
        rows += significant_share(samples, alpha)
    return pd.DataFrame(rows)


def significant_share(samples: NDArray[np.float64], alpha: float) -> list[dict[str, float]]:
    """Rows effect, n, power, se: the share of data sets (S, N, 4) with p < alpha per effect."""
    simulations, n = samples.shape[0], samples.shape[1]
    rows = []
    for name, f in contrast_f(samples).items():
        power = float(np.mean(stats.f.sf(f, 1, n - 1) < alpha))
        se = float(np.sqrt(power * (1 - power) / simulations))
        rows.append({"effect": name, "n": n, "power": power, "se": se})
    return rows


def wilson_interval(successes: int, trials: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (``proportion_confint(method="wilson")``).

    Notes
    -----
    With ``p = k / n`` and ``z`` the two-sided normal quantile of ``level``, the
    interval is ``(p + z^2 / 2n -+ z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n)``:
    inside [0, 1] and not degenerate at k = 0 or k = n, unlike ``p -+ z SE``.

    >>> [round(x, 3) for x in wilson_interval(1, 20)]
    [0.009, 0.236]
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise AnalysisError(
            f"need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}"
        )
    z = float(stats.norm.isf((1 - level) / 2))
    p = successes / trials
    centre = p + z**2 / (2 * trials)
    spread = z * np.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2))
    denominator = 1 + z**2 / trials
    return float((centre - spread) / denominator), float((centre + spread) / denominator)


def smallest_n(table: pd.DataFrame, target: float) -> dict[str, int | None]:
    """Per effect, the smallest N *on the grid* of ``table`` reaching ``target`` (None if none).

    For the exact smallest N use :func:`required_n`.
    """
    result: dict[str, int | None] = {}
    for name, rows in table.groupby("effect", sort=False):
        reached = rows[rows["power"] >= target]
        result[str(name)] = int(reached["n"].min()) if len(reached) else None
    return result
