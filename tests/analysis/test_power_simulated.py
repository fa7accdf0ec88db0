"""``xvr power --simulate``: the rate's interval, its table, and a null effect at alpha."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.proportion import proportion_confint

from analysis.errors import AnalysisError
from analysis.power import CONTRASTS, wilson_interval
from analysis.power_sim_cli import StudyOutcome, expected_matches, paper_matches, rejection_table
from study.cli import main


@pytest.mark.parametrize("trials", [1, 2, 7, 20, 200])
def test_the_wilson_interval_is_statsmodels_proportion_confint(trials: int) -> None:
    """Pinned to statsmodels 0.14 ``proportion_confint(k, n, alpha=.05, method="wilson")``."""
    for successes in range(trials + 1):
        expected = proportion_confint(successes, trials, alpha=0.05, method="wilson")
        assert wilson_interval(successes, trials) == pytest.approx(expected, abs=1e-12)
    assert wilson_interval(3, 10, 0.9) == pytest.approx(
        proportion_confint(3, 10, alpha=0.1, method="wilson"), abs=1e-12
    )


def test_an_impossible_count_is_refused() -> None:
    with pytest.raises(AnalysisError, match="successes <= trials"):
        wilson_interval(3, 2)


def _outcome(seed: int, p: float, rng: np.random.Generator) -> StudyOutcome:
    """A study whose every effect has p-value ``p``; cells with a pure XAI effect on tau."""
    rows = []
    for i in range(6):
        for xai in (False, True):
            for lidar in (False, True):
                value = 0.4 + 0.1 * xai + float(rng.normal(0, 0.05))
                rows.append(
                    {"participant": f"{seed}:P{i}", "xai": xai, "lidar": lidar, "tau": value}
                )
    effects = pd.DataFrame(
        [{"measure": "tau", "effect": name, "F": 1.0, "p": p} for name in CONTRASTS]
    )
    return StudyOutcome(seed, effects, pd.DataFrame(rows))


def test_the_rejection_table_counts_the_significant_studies() -> None:
    rng = np.random.default_rng(0)
    outcomes = [_outcome(s, 0.01 if s < 3 else 0.2, rng) for s in range(8)]
    table = rejection_table(outcomes, participants=6, alpha=0.05).set_index("effect")
    assert list(table["significant"]) == [3, 3, 3]
    assert table.loc["XAI", "rate"] == 3 / 8
    assert (table.loc["XAI", "wilson_low"], table.loc["XAI", "wilson_high"]) == pytest.approx(
        proportion_confint(3, 8, method="wilson")
    )
    # the analytic power of the pooled cells: a large XAI effect, no lidar effect
    assert table.loc["XAI", "power_simulated"] > 0.9
    assert table.loc["Lidar", "power_simulated"] < 0.3
    assert table.loc["XAI", "dz_paper"] == pytest.approx((15.20 / 24) ** 0.5)


@pytest.mark.slow
def test_a_null_effect_is_rejected_at_about_alpha() -> None:
    """Trust answered alike in every condition: Q7's three effects are null by construction.

    300 seeded studies of 24 (the shipped plans, questionnaires only), each
    effect's rejection rate inside the binomial 99.9 % range around alpha = .05
    (300 x .05 = 15; 4 to 29 rejections). The seeds are fixed, so the count is
    the same at every run: the bound documents the expectation and cannot flake.
    """
    from study.sim.calibrate import default_study, effect_table, pooled_cells
    from study.sim.participant import ByVisualisation, load_model

    model = load_model()
    q = model.questionnaire
    flat = tuple(
        dataclasses.replace(group, none=5.0, xai=5.0, lidar=5.0, both=5.0)
        if "trust" in group.names
        else group
        for group in q.constructs
    )
    same = ByVisualisation(0.7, 0.7, 0.7, 0.7)
    null = dataclasses.replace(
        model, questionnaire=dataclasses.replace(q, constructs=flat, condition_sd=same)
    )
    planned = default_study()
    rejections = {name: 0 for name in CONTRASTS}
    for seed in range(300):
        cells = pooled_cells(null, planned, [seed], trials=False)
        table = effect_table(cells, ("q7",)).set_index("effect")
        for name in CONTRASTS:
            rejections[name] += int(table.loc[name, "p"] < 0.05)
    for name, count in rejections.items():
        assert 4 <= count <= 29, (name, count)
    low, high = wilson_interval(sum(rejections.values()), 900)
    assert low < 0.05 < high


def test_the_simulations_targets_are_the_papers_values_the_analysis_compares_with() -> None:
    """study.sim may not import the analysis, so it keeps its own copy: the same numbers."""
    from analysis import power, published
    from study.sim import calibrate, targets

    assert {(m.lower(), e): f for (m, e), f in published.PUBLISHED_F.items()} == targets.PAPER_F
    assert targets.TAU_BY_XAI == published.PUBLISHED_TAU_BY_XAI
    assert targets.SIPA_BY_CONDITION == published.PUBLISHED_SIPA
    assert calibrate.CELLS == power.CELLS
    for name, contrast in power.CONTRASTS.items():
        np.testing.assert_array_equal(calibrate.CONTRASTS[name], contrast)


def test_a_study_with_the_papers_decisions_matches_all_twelve() -> None:
    from analysis.published import PUBLISHED_F

    rows = [
        {"measure": m, "effect": e, "F": f, "p": 0.01 if f > 4.28 else 0.4}
        for (m, e), f in PUBLISHED_F.items()
    ]
    paper = StudyOutcome(0, pd.DataFrame(rows), pd.DataFrame())
    flipped = pd.DataFrame(rows).assign(p=lambda t: 0.41 - t["p"])  # 0.01 <-> 0.4
    assert paper_matches([paper, StudyOutcome(1, flipped, pd.DataFrame())], 0.05) == [12, 0]


def test_the_expected_matches_are_statsmodels_powers_summed() -> None:
    """At the paper's dz each effect is matched with its power, or one minus it if not found."""
    from statsmodels.stats.power import TTestPower

    from analysis.published import PUBLISHED_F

    expected = 0.0
    for f in PUBLISHED_F.values():
        power = TTestPower().power(effect_size=(f / 24) ** 0.5, nobs=24, alpha=0.05)
        expected += power if f > 4.28 else 1 - power
    assert expected_matches(24, 0.05) == pytest.approx(expected, abs=1e-9)
    assert 9.0 < expected < 9.2  # five effects found, seven not, most of them underpowered


@pytest.mark.slow
def test_xvr_power_simulate_runs_whole_studies_alike_in_a_pool_and_in_process(
    tmp_path: Path,
) -> None:
    """Two studies of four participants each, in two worker processes and in this one."""
    from analysis.power_sim_cli import simulate_studies
    from study.server.opening import load_inputs
    from study.sim.inprocess import PlannedStudy
    from study.sim.participant import load_model

    out = tmp_path / "power"
    args = ["power", "--simulate", "2", "--participants", "4", "--workers", "2"]
    assert main([*args, "--seed", "7", "--out", str(out), "--quiet"]) == 0
    table = pd.read_csv(out / "power_simulated.csv")
    assert len(table) == 12 and set(table["studies"]) == {2}
    assert (out / "power_simulated.png").stat().st_size > 0
    assert (out / "power_simulated.pdf").stat().st_size > 0
    assert table["rate"].between(table["wilson_low"], table["wilson_high"]).all()
    markdown = (out / "power_simulated.md").read_text(encoding="utf-8")
    assert "Of the paper's 12 significance decisions" in markdown
    assert "| 0." not in markdown and "(0." not in markdown  # rates and powers as APA prints them
    planned = PlannedStudy.of(load_inputs("power-simulation"), 4)
    alone = simulate_studies(planned, load_model(), [7, 8], workers=0, progress=False)
    again = rejection_table(alone, 4, 0.05)
    pd.testing.assert_frame_equal(again, table, check_dtype=False)


def test_simulate_refuses_a_study_too_small_to_analyse(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["power", "--simulate", "2", "--participants", "1", "--out", str(tmp_path)]) == 2
    assert "need at least 1 study of at least 2 participants" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_simulate_refuses_a_negative_worker_count(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["power", "--simulate", "2", "--workers", "-1", "--out", str(tmp_path)]) == 2
    assert "--workers -1: give a number of worker processes" in capsys.readouterr().err
