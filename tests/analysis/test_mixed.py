"""The mixed model and the rmANOVA against R: lme4 + lmerTest and afex on fixed datasets.

The reference numbers were computed by ``tests/fixtures/r/make_reference.R`` (R 4.2.2,
lme4 1.1-31, lmerTest 3.1-3, afex 1.2-1; the versions are in the JSON) on the dataset it
wrote beside itself, ``trials.csv``, and on ``trials_boundary.csv`` (a fit with variances at
0); these tests read them and never run R. Tolerances: REML criterion 1e-6 absolute, fixed
effects 1e-6 absolute, SE, t and Satterthwaite df 1e-5 relative, p 1e-4 relative, variance
components 1e-4 relative (lme4's bobyqa stops at a looser tolerance than our L-BFGS-B).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from analysis import mixed
from analysis.anova import rm_anova_two_way
from analysis.mixed import SLOPES, MixedModelResult, mixed_model, positive_inverse
from analysis.robustness import contrast_scores, wide_cells

FIXTURES = Path(__file__).parents[1] / "fixtures" / "r"
R_TERMS = {"(Intercept)": "Intercept", "x": "XAI", "l": "Lidar", "x:l": "XAI × Lidar"}
R_COMPONENTS = {
    ("scenario", "(Intercept)"): "scenario",
    ("participant", "(Intercept)"): "participant",
    ("participant", "x"): "participant: XAI slope",
    ("participant", "l"): "participant: Lidar slope",
    ("participant", "xl"): "participant: XAI × Lidar slope",
    ("Residual", ""): "residual",
}


@pytest.fixture(scope="module")
def reference() -> dict[str, Any]:
    reference: dict[str, Any] = json.loads((FIXTURES / "reference.json").read_text("utf-8"))
    return reference


@pytest.fixture(scope="module")
def trials() -> pd.DataFrame:
    return pd.read_csv(FIXTURES / "trials.csv")


def _r_coefficients(model: dict[str, Any]) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "term": [R_TERMS[t] for t in model["term"]],
            "estimate": model["estimate"],
            "SE": model["se"],
            "df": model["df"],
            "t": model["t"],
            "p": model["p"],
        }
    ).set_index("term")


def _r_variance(model: dict[str, Any]) -> pd.Series:
    # lme4 names the uncorrelated terms' groups participant, participant.1, ...
    groups = [g.split(".")[0] for g in model["variance_group"]]
    keys = [R_COMPONENTS[(g, t)] for g, t in zip(groups, model["variance_term"], strict=True)]
    return pd.Series(model["variance"], index=keys)


def _compare(result: MixedModelResult, expected: dict[str, Any]) -> None:
    """Our fit against lme4 + lmerTest's, at the tolerances the module docstring states."""
    assert result.reml_criterion == pytest.approx(expected["reml_criterion"], abs=1e-6)
    ours = result.coefficients.set_index("term")
    r = _r_coefficients(expected)
    np.testing.assert_allclose(ours["estimate"], r["estimate"], atol=1e-6)
    np.testing.assert_allclose(ours["SE"], r["SE"], rtol=1e-5)
    # Satterthwaite df: ours by central differences, lmerTest's by Richardson extrapolation
    np.testing.assert_allclose(ours["df"], r["df"], rtol=1e-5)
    np.testing.assert_allclose(ours["t"], r["t"], rtol=1e-5)
    np.testing.assert_allclose(ours["p"], r["p"], rtol=1e-4, atol=1e-12)
    variance = result.variance.set_index("component")["variance"]
    r_variance = _r_variance(expected)
    np.testing.assert_allclose(variance[r_variance.index], r_variance, rtol=1e-4, atol=1e-9)


@pytest.mark.parametrize(("model", "slopes"), [("mixed_slopes", SLOPES), ("mixed_intercepts", ())])
def test_mixed_model_equals_lme4_and_lmertest(
    reference: dict[str, Any], trials: pd.DataFrame, model: str, slopes: tuple[str, ...]
) -> None:
    result = mixed_model(trials, slopes=slopes)
    assert result.slopes == slopes and result.fallback == "" and result.converged
    _compare(result, reference[model])


def test_a_fit_on_the_boundary_equals_lme4_and_states_its_fallback(
    reference: dict[str, Any],
) -> None:
    # the small synthetic study: no participant variance at all, a scenario variance of
    # 0.2 % (theta .042), where a gradient search that touches theta = 0 stays there
    trials = pd.read_csv(FIXTURES / "trials_boundary.csv")
    result = mixed_model(trials)
    assert result.slopes == () and result.structure == "(1 | participant) + (1 | scenario)"
    assert result.fallback == ("the slope variance of XAI, Lidar, XAI × Lidar was estimated at 0")
    expected = reference["mixed_boundary"]
    assert expected["singular"] and expected["theta"][1] == 0.0
    assert result.variance_of("participant") == 0.0
    _compare(result, expected)


def test_random_slopes_give_the_interaction_about_n_minus_one_df(
    reference: dict[str, Any], trials: pd.DataFrame
) -> None:
    # why the slopes matter: with intercepts only the trials count as independent
    # replications of each participant's effect (df near 1,100, p = .035), with slopes
    # the participants do (df near 23, p = .069), as in the rmANOVA
    slopes, intercepts = reference["mixed_slopes"], reference["mixed_intercepts"]
    assert slopes["df"][3] == pytest.approx(23, abs=0.5) and intercepts["df"][3] > 1000
    assert slopes["p"][3] > 0.05 > intercepts["p"][3]
    result = mixed_model(trials)
    assert result.coefficients["df"].iloc[3] == pytest.approx(slopes["df"][3], rel=1e-4)


@pytest.mark.parametrize("call", ["rm_anova", "rm_anova_car"])
def test_rm_anova_equals_afex(reference: dict[str, Any], trials: pd.DataFrame, call: str) -> None:
    cells = trials.groupby(["participant", "xai", "lidar"], as_index=False)["tau"].mean()
    cells = cells.astype({"xai": bool, "lidar": bool})
    table = rm_anova_two_way(cells, dv="tau").table
    expected = reference[call]  # afex's aov_ez and aov_car
    assert expected["effect"] == ["xai", "lidar", "xai:lidar"]
    np.testing.assert_allclose(table["df1"], expected["df1"])
    np.testing.assert_allclose(table["df2"], expected["df2"])
    np.testing.assert_allclose(table["F"], expected["F"], rtol=1e-9)
    np.testing.assert_allclose(table["p"], expected["p"], rtol=1e-9)
    np.testing.assert_allclose(table["np2"], expected["pes"], rtol=1e-9)


@pytest.mark.parametrize(
    ("failing", "kept"), [({5}, ("XAI", "Lidar")), ({5, 4}, ()), ({5, 4, 2}, ())]
)
def test_a_fit_that_does_not_converge_steps_down_and_says_so(
    trials: pd.DataFrame,
    monkeypatch: pytest.MonkeyPatch,
    failing: set[int],
    kept: tuple[str, ...],
) -> None:
    # the optimiser reports failure for the structures with these many random terms
    # (5: intercept, three slopes, scenario; 4: without the interaction slope; 2: none)
    minimise = mixed._minimise

    def reported(deviance: Any, k: int) -> Any:
        result = minimise(deviance, k)
        result.success = k not in failing
        return result

    monkeypatch.setattr(mixed, "_minimise", reported)
    result = mixed_model(trials)
    assert result.slopes == kept
    assert result.fallback.startswith(
        "the fit with slopes XAI, Lidar, XAI × Lidar did not converge"
    )
    assert ("the fit with slopes XAI, Lidar did not converge" in result.fallback) == (4 in failing)
    assert result.converged == (2 not in failing)
    assert result.warnings == (
        () if result.converged else ("the REML optimiser did not report convergence",)
    )
    assert {f"participant: {s} slope" for s in SLOPES if s not in kept}.isdisjoint(
        result.variance["component"]
    )


def test_fixed_effects_are_the_rmanova_contrasts_in_a_balanced_design(
    trials: pd.DataFrame,
) -> None:
    # +-1/2 coding: each fixed effect estimates the mean of the participants' contrasts
    cells = trials.groupby(["participant", "xai", "lidar"], as_index=False)["tau"].mean()
    cells = cells.astype({"xai": bool, "lidar": bool})
    contrasts = contrast_scores(wide_cells(cells, "tau"))
    estimates = mixed_model(trials).coefficients.set_index("term")["estimate"]
    for effect, scores in contrasts.items():
        assert estimates[effect] == pytest.approx(scores.mean(), abs=0.01)


def test_the_hessian_is_inverted_on_its_positive_eigenvalues_as_lmertest_does() -> None:
    generator = np.random.default_rng(3)
    basis = np.linalg.qr(generator.normal(size=(3, 3)))[0]
    definite = basis @ np.diag([4.0, 2.0, 0.5]) @ basis.T
    inverse, warnings = positive_inverse(definite)
    np.testing.assert_allclose(inverse, np.linalg.inv(definite), rtol=1e-10)
    assert warnings == ()
    flat = basis @ np.diag([4.0, 2.0, 1e-12]) @ basis.T  # one parameter undetermined
    inverse, warnings = positive_inverse(flat)
    np.testing.assert_allclose(inverse, np.linalg.pinv(flat, rcond=1e-9, hermitian=True))
    assert len(warnings) == 1 and "1 eigenvalue(s) near 0" in warnings[0]
    saddle = basis @ np.diag([4.0, 2.0, -0.5]) @ basis.T  # not a minimum
    inverse, warnings = positive_inverse(saddle)
    positive_part = basis @ np.diag([4.0, 2.0, 0.0]) @ basis.T
    np.testing.assert_allclose(inverse, np.linalg.pinv(positive_part, hermitian=True), atol=1e-12)
    assert len(warnings) == 1 and "1 negative eigenvalue(s)" in warnings[0]


def test_the_r_fixture_fits_have_no_warnings(trials: pd.DataFrame) -> None:
    assert mixed_model(trials).warnings == ()
    assert mixed_model(pd.read_csv(FIXTURES / "trials_boundary.csv")).warnings == ()
