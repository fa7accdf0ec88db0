"""Power of the 2 x 2 within design: analytic vs statsmodels and Monte-Carlo, F vs the rmANOVA."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.power import TTestPower

from analysis.anova import rm_anova_two_way
from analysis.errors import AnalysisError
from analysis.power import (
    CELLS,
    EffectSizes,
    analytic_power,
    contrast_f,
    required_n,
    simulated_power,
    smallest_n,
)
from study.cli import main

EFFECTS = EffectSizes.from_summary([0.40, 0.50, 0.42, 0.56], sd=0.15, r=0.5)


def test_analytic_power_equals_statsmodels_paired_t_power() -> None:
    # Source: statsmodels TTestPower (one-sample/paired t, two-sided); a 1-df within
    # effect's F(1, N-1) is the squared t of its contrast score, so the powers agree.
    table = analytic_power(EFFECTS, [6, 12, 24, 40])
    for row in table.itertuples():
        expected = TTestPower().power(effect_size=abs(row.dz), nobs=row.n, alpha=0.05)
        assert row.power == pytest.approx(expected, abs=1e-9)


def test_monte_carlo_agrees_with_analytic_power() -> None:
    analytic = analytic_power(EFFECTS, [8, 16]).set_index(["effect", "n"])["power"]
    simulated = simulated_power(EFFECTS, [8, 16], simulations=4000, seed=3)
    for row in simulated.itertuples():
        assert abs(row.power - analytic[(row.effect, row.n)]) < 4 * max(row.se, 0.004)


def test_contrast_f_equals_the_rmanova_f() -> None:
    rng = np.random.default_rng(7)
    data = rng.multivariate_normal(EFFECTS.means, EFFECTS.covariance, 12)
    cells = pd.DataFrame(
        [
            {"participant": p, "xai": xai, "lidar": lidar, "tau": data[p, k]}
            for p in range(12)
            for k, (xai, lidar) in enumerate(CELLS)
        ]
    )
    anova = rm_anova_two_way(cells, dv="tau").table.set_index("effect")["F"]
    for name, f in contrast_f(data).items():
        assert f == pytest.approx(anova[name], rel=1e-10)


def test_effect_sizes_estimated_from_cells_recover_the_generating_ones() -> None:
    rng = np.random.default_rng(0)
    data = rng.multivariate_normal(EFFECTS.means, EFFECTS.covariance, 4000)
    cells = pd.DataFrame(
        [
            {"participant": p, "xai": xai, "lidar": lidar, "tau": data[p, k]}
            for p in range(len(data))
            for k, (xai, lidar) in enumerate(CELLS)
        ]
    )
    estimated = EffectSizes.from_cells(cells, "tau", "test")
    np.testing.assert_allclose(estimated.means, EFFECTS.means, atol=0.01)
    np.testing.assert_allclose(estimated.covariance, EFFECTS.covariance, atol=0.002)


def test_smallest_n_and_bad_inputs() -> None:
    table = analytic_power(EFFECTS, list(range(4, 41)))
    needed = smallest_n(table, 0.8)
    assert needed["XAI"] is not None
    xai = table[table["effect"] == "XAI"].set_index("n")["power"]
    assert xai[needed["XAI"]] >= 0.8 > xai[needed["XAI"] - 1]
    with pytest.raises(AnalysisError, match="sd > 0"):
        EffectSizes.from_summary([0, 0, 0, 0], sd=0.0, r=0.5)


@pytest.mark.slow
def test_power_command_writes_table_and_curve(tmp_path: Path) -> None:
    out = tmp_path / "power"
    args = [
        "power",
        "--means",
        "0.4",
        "0.5",
        "0.42",
        "0.56",
        "--sd",
        "0.15",
        "--n",
        "4",
        "20",
        "4",
        "--simulations",
        "500",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(args) == 0
    table = pd.read_csv(out / "power.csv")
    assert set(table.columns) >= {"effect", "n", "power", "power_mc", "se_mc"}
    assert len(table) == 3 * 5
    assert (out / "power_curve.pdf").stat().st_size > 0
    markdown = (out / "power.md").read_text(encoding="utf-8")
    assert "| XAI |" in markdown
    # a power cannot exceed 1: printed as APA does, without a leading zero
    assert re.search(r"\| XAI \| \d+ \| \.\d{3} \| \.\d{3} \(\.\d{3}\) \|", markdown)


def test_power_command_without_effect_sizes_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["power", "--quiet"]) == 2
    assert "give DATA_DIR" in capsys.readouterr().err


@pytest.mark.slow
def test_power_from_a_recorded_study(synthetic_study: Path, tmp_path: Path) -> None:
    out = tmp_path / "p"
    assert (
        main(
            [
                "power",
                str(synthetic_study),
                "--dv",
                "SIPA",
                "--n",
                "4",
                "12",
                "4",
                "--simulations",
                "0",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert "SIPA of immersive-xai (N = 8)" in (out / "power.md").read_text(encoding="utf-8")


@pytest.mark.slow
def test_power_with_the_simulated_participant_model(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    args = [
        "power",
        "--means",
        "0.4",
        "0.6",
        "0.4",
        "0.6",
        "--sd",
        "0.1",
        "--model",
        "sim",
        "--simulations",
        "2",
        "--n",
        "3",
        "3",
        "1",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(args) == 0
    table = pd.read_csv(out / "power.csv")
    assert table["power_mc"].between(0, 1).all() and len(table) == 3


def test_power_of_a_null_effect_is_alpha_not_negative() -> None:
    """scipy's ncf.sf(nc=0) is -0.95 in the pinned version; the power must be alpha."""
    null = EffectSizes.from_summary([0.42, 0.42, 0.42, 0.42], sd=0.12, r=0.5)
    table = analytic_power(null, [4, 10, 24])
    np.testing.assert_allclose(table["power"], 0.05, atol=1e-12)
    reference = TTestPower().power(effect_size=0.0, nobs=24, alpha=0.05)
    assert table["power"].iloc[-1] == pytest.approx(reference, abs=1e-12)
    assert required_n(0.0, 0.8) is None


@pytest.mark.parametrize("dz", [1.237, 0.5, -0.295, 0.177])
def test_required_n_is_the_exact_smallest_n(dz: float) -> None:
    n = required_n(dz, 0.8)
    assert n is not None
    solver = TTestPower()
    assert solver.power(effect_size=abs(dz), nobs=n, alpha=0.05) >= 0.8
    assert solver.power(effect_size=abs(dz), nobs=n - 1, alpha=0.05) < 0.8


@pytest.mark.slow
def test_power_command_says_the_exact_n_beside_the_grid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["power", "--means", "0.42", "0.50", "0.41", "0.54", "--sd", "0.12"]
    args += ["--n", "10", "60", "10", "--simulations", "0", "--out", str(tmp_path), "--quiet"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "XAI: dz = 1.24; power .80 reached at N = 8 (exact search; on the grid" in out
    assert "10-60 step 10: N = 10)" in out


def test_power_has_no_gaps_where_scipy_loses_the_lower_tail() -> None:
    """Before: scipy's nct.cdf far in the lower tail is NaN, so the power of XAI on the demo
    data (dz about 1.4) was NaN at N = 34, 36, 40, ... (empty cells, gaps in the curve)."""
    ns = list(range(2, 301))
    for dz in (0.05, 0.65, 1.4, 3.0, 6.0):
        effects = EffectSizes.from_summary([0.0, dz * 0.1, 0.0, dz * 0.1], sd=0.1, r=0.5)
        table = analytic_power(effects, ns)
        assert table["power"].notna().all(), dz
        assert table["power"].between(0.0, 1.0).all(), dz
    reference = TTestPower().power(effect_size=0.65, nobs=150, alpha=0.05)
    assert required_n(0.65, 0.8) is not None
    from analysis.power import contrast_power

    assert contrast_power(0.65, 150) == pytest.approx(reference, abs=1e-9)


def test_power_beyond_the_largest_n_is_not_reached(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before: a tiny Lidar effect printed "reached at N = 46678"."""
    assert required_n(0.013, 0.8) is None
    args = ["power", "--means", "0.42", "0.50", "0.4205", "0.5005", "--sd", "0.12"]
    args += ["--simulations", "0", "--out", str(tmp_path), "--quiet"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "Lidar: dz = 0.01; power .80 not reached by N = 1,000\n" in out
    assert "not reached by N = 1,000 |" in (tmp_path / "power.md").read_text(encoding="utf-8")
    assert "nan" not in (tmp_path / "power.md").read_text(encoding="utf-8")


def test_effect_sizes_need_two_complete_participants_and_a_varying_contrast() -> None:
    rows = [
        {"participant": p, "xai": x, "lidar": lidar, "tau": value}
        for p, values in (("P001", (0.3, 0.5, 0.35, 0.6)), ("P002", (0.4, 0.5, 0.3, 0.7)))
        for (x, lidar), value in zip(CELLS, values, strict=True)
    ]
    cells = pd.DataFrame(rows)
    assert EffectSizes.from_cells(cells, "tau", "two").source == "two (N = 2)"
    with pytest.raises(AnalysisError, match=r"1 participant.* needs at least 2"):
        EffectSizes.from_cells(cells[cells["participant"] == "P001"], "tau", "one")
    same = cells.assign(tau=cells["xai"].astype(float) + cells["lidar"] * 0.1)
    with pytest.raises(AnalysisError, match="XAI contrasts are all 1"):
        EffectSizes.from_cells(same, "tau", "same")
    with pytest.raises(AnalysisError, match="r < 1"):
        EffectSizes.from_summary([0, 1, 0, 1], sd=0.1, r=1.0)
