"""The added analyses, each against another tool: statsmodels, pingouin, scipy, or a series."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import special, stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.weightstats import DescrStatsW

from analysis.anova import partial_eta_squared_ci, rm_anova_two_way
from analysis.errors import DataError
from analysis.mixed import mixed_model, mixed_model_frame
from analysis.robustness import (
    contrast_scores,
    holm,
    mean_ci,
    paired_t,
    simple_effects,
    wide_cells,
    wilcoxon_contrasts,
)


def _cells(n: int, seed: int, *, interaction: float = 0.8, integer: bool = False) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n):
        base = rng.normal(4, 1)
        for xai in (False, True):
            for lidar in (False, True):
                value = base + 0.5 * xai + 0.3 * lidar - interaction * xai * lidar
                value += rng.normal(0, 0.6)
                rows.append(
                    {
                        "participant": f"P{p:03d}",
                        "xai": xai,
                        "lidar": lidar,
                        "y": float(np.clip(np.rint(value), 1, 7)) if integer else value,
                    }
                )
    return pd.DataFrame(rows)


@pytest.mark.parametrize("seed", range(5))
def test_holm_equals_statsmodels_multipletests(seed: int) -> None:
    p = np.random.default_rng(seed).uniform(0, 0.2, 9) ** 2
    expected = multipletests(p, method="holm")[1]
    np.testing.assert_allclose(holm(p), expected, rtol=0, atol=1e-15)


def test_holm_leaves_nan_out_of_the_family() -> None:
    adjusted = holm([0.01, np.nan, 0.04])
    np.testing.assert_allclose(adjusted[[0, 2]], multipletests([0.01, 0.04], method="holm")[1])
    assert np.isnan(adjusted[1])


def test_simple_effects_equal_pingouin_paired_t_and_statsmodels_ci() -> None:
    wide = wide_cells(_cells(14, 3), "y")
    table = simple_effects(wide).set_index(["effect", "at"])
    pairs = {
        ("XAI", "Lidar absent"): ((True, False), (False, False)),
        ("XAI", "Lidar present"): ((True, True), (False, True)),
        ("Lidar", "XAI absent"): ((False, True), (False, False)),
        ("Lidar", "XAI present"): ((True, True), (True, False)),
    }
    for key, (a, b) in pairs.items():
        reference = pg.ttest(wide[a], wide[b], paired=True).iloc[0]
        row = table.loc[key]
        assert row["t"] == pytest.approx(reference["T"], abs=1e-10)
        assert row["df"] == reference["dof"]
        assert row["p"] == pytest.approx(reference["p_val"], rel=1e-9)
        assert row["dz"] == pytest.approx(reference["T"] / np.sqrt(len(wide)), rel=1e-12)
        low, high = DescrStatsW((wide[a] - wide[b]).to_numpy()).tconfint_mean(0.05)
        assert (row["ci95_low"], row["ci95_high"]) == pytest.approx((low, high), abs=1e-12)
    np.testing.assert_allclose(table["p_holm"], multipletests(table["p"], method="holm")[1])


def test_mean_ci_equals_scipy_t_interval() -> None:
    x = np.random.default_rng(2).normal(0.5, 0.1, 24)
    expected = stats.t.interval(0.95, 23, loc=x.mean(), scale=stats.sem(x))
    assert mean_ci(x) == pytest.approx(expected, abs=1e-14)


def _ncf_cdf_by_series(x: float, df1: float, df2: float, nc: float) -> float:
    """P(F <= x) of the noncentral F as a Poisson mixture of regularised incomplete betas."""
    y = df1 * x / (df1 * x + df2)
    j = np.arange(0, 2000)
    weights = stats.poisson.pmf(j, nc / 2)
    return float(np.sum(weights * special.betainc(df1 / 2 + j, df2 / 2, y)))


def _bound_by_bisection(f: float, df1: float, df2: float, target: float) -> float:
    if _ncf_cdf_by_series(f, df1, df2, 0.0) <= target:
        return 0.0
    low, high = 0.0, 400.0
    for _ in range(100):
        middle = (low + high) / 2
        if _ncf_cdf_by_series(f, df1, df2, middle) > target:
            low = middle
        else:
            high = middle
    return (low + high) / 2


@pytest.mark.parametrize(("f", "df2"), [(15.2, 23), (4.43, 23), (0.2, 23), (22.77, 23), (3.0, 7)])
def test_partial_eta_squared_ci_equals_an_independent_noncentral_f_inversion(
    f: float, df2: int
) -> None:
    low, high = partial_eta_squared_ci(f, 1, df2)
    total = 1 + df2 + 1
    expected_low = _bound_by_bisection(f, 1, df2, 0.95)
    expected_high = _bound_by_bisection(f, 1, df2, 0.05)
    assert low == pytest.approx(expected_low / (expected_low + total), abs=1e-7)
    assert high == pytest.approx(expected_high / (expected_high + total), abs=1e-7)
    np2 = f / (f + df2)
    assert low <= np2 <= high


def test_the_anova_table_carries_the_ci() -> None:
    table = rm_anova_two_way(_cells(10, 4), dv="y").table
    for _, row in table.iterrows():
        expected = partial_eta_squared_ci(row["F"], row["df1"], row["df2"])
        assert (row["np2_ci90_low"], row["np2_ci90_high"]) == pytest.approx(expected)


def test_wilcoxon_contrasts_equal_scipy_and_pingouin_on_tied_likert_data() -> None:
    wide = wide_cells(_cells(16, 5, integer=True), "y")
    table = wilcoxon_contrasts(wide, "Q7: Trust").set_index("effect")
    for effect, d in contrast_scores(wide).items():
        values = d.to_numpy()
        reference = stats.wilcoxon(values, zero_method="wilcox", method="approx")
        row = table.loc[effect]
        assert row["W"] == pytest.approx(reference.statistic)
        assert row["p"] == pytest.approx(reference.pvalue, rel=1e-12)
        rbc = pg.wilcoxon(values, np.zeros_like(values)).iloc[0]["RBC"]
        assert row["rank_biserial"] == pytest.approx(rbc, abs=1e-12)
        assert row["n_nonzero"] == int((values != 0).sum())
    np.testing.assert_allclose(table["p_holm"], multipletests(table["p"], method="holm")[1])


def test_wilcoxon_is_exact_without_ties_and_matches_scipy_exact() -> None:
    rng = np.random.default_rng(9)
    wide = wide_cells(_cells(10, 6), "y") + rng.normal(0, 1e-3, (10, 4))
    table = wilcoxon_contrasts(wide, "Q8").set_index("effect")
    d = contrast_scores(wide)["XAI"].to_numpy()
    assert table.at["XAI", "p"] == pytest.approx(stats.wilcoxon(d, method="exact").pvalue)


def _trials(seed: int, sd_participant: float, sd_scenario: float) -> pd.DataFrame:
    """A balanced design: each scenario in every condition across participants (rotated)."""
    rng = np.random.default_rng(seed)
    n_p, n_s = 16, 24
    pe, se = rng.normal(0, sd_participant, n_p), rng.normal(0, sd_scenario, n_s)
    rows = []
    for p in range(n_p):
        for s in range(n_s):
            k = (s + p) % 4
            xai, lidar = bool(k % 2), bool(k // 2)
            tau = 0.4 + 0.2 * xai + 0.05 * lidar + pe[p] + se[s] + rng.normal(0, 0.1)
            rows.append(
                {
                    "participant": f"P{p:02d}",
                    "scenario_id": f"S{s:02d}",
                    "xai": xai,
                    "lidar": lidar,
                    "tau": tau,
                }
            )
    return pd.DataFrame(rows)


def test_mixed_model_inputs_and_its_variance_components() -> None:
    trials = _trials(1, sd_participant=0.05, sd_scenario=0.25)
    trials.loc[3, "tau"] = np.nan  # a constant-ground-truth trial has no tau: left out
    participants = sorted(trials["participant"].unique())[:-1]
    frame = mixed_model_frame(trials, participants)
    # the model sees the scored trials of the given participants only, coded 0/1
    assert len(frame) == trials["tau"].notna().sum() - 24
    assert set(frame["xai"]) == {0, 1} and frame["xai"].dtype.kind == "i"
    assert frame["participant"].nunique() == 15 and frame["scenario"].nunique() == 24
    result = mixed_model(frame)
    assert (result.n_trials, result.n_participants, result.n_scenarios) == (len(frame), 15, 24)
    # the estimates recover the generating values (lme4's numbers: tests/analysis/test_mixed.py)
    assert result.variance_of("scenario") > 5 * result.variance_of("participant")
    assert result.variance_of("residual") == pytest.approx(0.01, rel=0.25)
    estimates = result.coefficients.set_index("term")["estimate"]
    assert estimates["XAI"] == pytest.approx(0.2, abs=0.04)
    assert estimates["XAI × Lidar"] == pytest.approx(0.0, abs=0.05)


def test_rm_anova_names_duplicated_participant_cells() -> None:
    cells = _cells(6, 1)
    cells = pd.concat([cells, cells.iloc[[5]]], ignore_index=True)
    with pytest.raises(DataError, match=r"P001 xai=False lidar=True \(rows 5, 24\)"):
        rm_anova_two_way(cells, dv="y")


def test_a_paired_t_of_identical_differences_is_nan_not_infinite() -> None:
    """A tiny pilot's Likert differences can all be equal: SD 0, t and dz undefined."""
    result = paired_t([2, 3, 4], [1, 2, 3])
    assert np.isnan(result["t"]) and np.isnan(result["p"]) and np.isnan(result["dz"])
    assert result["mean_difference"] == 1.0
