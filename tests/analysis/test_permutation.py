"""The sign-flip permutation test: exact by brute force, equal to scipy, Monte-Carlo near it."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.permutation import sign_flip_effects, sign_flip_test
from analysis.robustness import contrast_scores


def _brute_force_p(d: np.ndarray) -> float:
    """Every one of the 2^N sign patterns listed, the share with |sum| >= |observed sum|."""
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=len(d))))
    sums = np.abs(signs @ d)
    return float(np.mean(sums >= abs(d.sum()) - 1e-9))


def _scipy_paired_p(x: np.ndarray, y: np.ndarray) -> float:
    """scipy's exact paired permutation test of mean(x - y) (swaps x_i and y_i)."""
    result = stats.permutation_test(
        (x, y),
        lambda a, b, axis: np.mean(a - b, axis=axis),
        permutation_type="samples",
        n_resamples=np.inf,
        alternative="two-sided",
    )
    return float(result.pvalue)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 10, 11])
def test_exact_p_counts_every_sign_pattern(n: int) -> None:
    d = np.random.default_rng(n).normal(0.3, 1.0, n)
    result = sign_flip_test(d)
    assert result.method == "exact" and result.flips == 2**n and result.se == 0.0
    assert result.p == pytest.approx(_brute_force_p(d), abs=1e-15)


def test_ties_count_as_reaching_the_observed_sum() -> None:
    # Likert contrasts: many sign patterns give exactly the observed |sum|
    d = np.array([1.0, -1.0, 2.0, 0.5, 0.5, 1.0, 0.0, 1.5, -0.5])
    assert sign_flip_test(d).p == pytest.approx(_brute_force_p(d), abs=1e-15)
    third = np.array([1 / 3, 1 / 3, 2 / 3, -1 / 3, 1.0, 2 / 3])  # sums off by rounding
    assert sign_flip_test(third).p == pytest.approx(_brute_force_p(third), abs=1e-15)


@pytest.mark.parametrize("seed", range(6))
def test_equals_scipy_paired_permutation_test(seed: int) -> None:
    generator = np.random.default_rng(seed)
    n = int(generator.integers(4, 12))
    x = generator.normal(0.5, 0.2, n)
    y = x + generator.exponential(0.1, n) - 0.08  # skewed differences, as the ranking's
    if seed % 2:  # integer answers with ties, as the questionnaire's
        x, y = np.round(x * 7), np.round(y * 7)
    assert sign_flip_test(x - y).p == pytest.approx(_scipy_paired_p(x, y), abs=1e-12)


def test_all_zero_contrasts_give_p_one() -> None:
    assert sign_flip_test(np.zeros(5)).p == 1.0


def test_monte_carlo_is_seeded_near_the_exact_p_and_states_its_error() -> None:
    d = np.random.default_rng(4).exponential(1.0, 22) - 0.7
    exact = sign_flip_test(d)
    sampled = sign_flip_test(d, exact_max_n=10)
    assert sampled.method == "monte carlo" and sampled.flips == 200_000
    assert sampled.se == pytest.approx(np.sqrt(sampled.p * (1 - sampled.p) / 200_000))
    assert abs(sampled.p - exact.p) < 4 * sampled.se
    assert sign_flip_test(d, exact_max_n=10) == sampled


def test_twenty_four_participants_are_exact() -> None:
    d = np.random.default_rng(24).normal(-0.05, 0.2, 24)
    result = sign_flip_test(d)
    assert result.method == "exact" and result.flips == 2**24
    sampled = sign_flip_test(d, exact_max_n=0)
    assert abs(sampled.p - result.p) < 4 * sampled.se


def _wide(values: np.ndarray) -> pd.DataFrame:
    columns = pd.MultiIndex.from_product([[False, True], [False, True]], names=["xai", "lidar"])
    return pd.DataFrame(values, columns=columns, index=[f"P{i:03d}" for i in range(len(values))])


def test_effects_use_each_effects_contrast_and_flag_disagreement() -> None:
    generator = np.random.default_rng(3)
    wide = _wide(generator.normal(0.5, 0.1, (9, 4)) + np.array([0, 0, 0.2, 0.2]))
    frame = sign_flip_effects(wide, "tau", [20.0, 0.1, 0.3], [0.001, 0.9, 0.04])
    assert frame["effect"].tolist() == ["XAI", "Lidar", "XAI × Lidar"]
    for effect, scores in contrast_scores(wide).items():
        row = frame[frame["effect"] == effect].iloc[0]
        assert row["p_perm"] == sign_flip_test(scores.to_numpy()).p
    expected = ((frame["p_F"] < 0.05) != (frame["p_perm"] < 0.05)).tolist()
    assert frame["disagree"].tolist() == expected
    assert frame["disagree"].iloc[2]  # F says .04, the contrasts are noise


def _skewed_interaction_wide(n: int = 24) -> pd.DataFrame:
    # 18 of 24 interaction contrasts negative, 5 small positive ones and one far out: the
    # outlier holds the mean near 0 (F and sign-flip not significant), while the typical
    # participant's contrast is negative (the signed-rank test is)
    generator = np.random.default_rng(7)
    contrast = -generator.uniform(0.05, 0.15, n)
    contrast[18:23] = generator.uniform(0.005, 0.02, 5)
    contrast[23] = 2.0
    base = np.repeat(generator.normal(0.5, 0.05, (n, 1)), 4, axis=1)
    base[:, 3] += contrast  # the XAI and Lidar cell carries the interaction
    return _wide(base)


def _skewed_interaction_tests() -> tuple[np.ndarray, pd.DataFrame]:
    """The interaction's contrast scores and the tests of every effect, with its real F."""
    wide = _skewed_interaction_wide()
    scores = contrast_scores(wide)["XAI × Lidar"].to_numpy()
    t = stats.ttest_1samp(scores, 0.0)
    f, p = [1.0, 1.0, float(t.statistic) ** 2], [0.5, 0.5, float(t.pvalue)]
    return scores, sign_flip_effects(wide, "tau", f, p)


def test_the_signed_rank_test_and_normality_stand_beside_it() -> None:
    scores, frame = _skewed_interaction_tests()
    row = frame.iloc[2]
    assert row["p_signed_rank"] == pytest.approx(stats.wilcoxon(scores).pvalue, rel=1e-12)
    assert row["shapiro_p"] == pytest.approx(stats.shapiro(scores).pvalue, rel=1e-12)
    assert (row["n_negative"], row["n_positive"]) == (
        int((scores < 0).sum()),
        int((scores > 0).sum()),
    )
    assert row["p_F"] > 0.05 and row["p_perm"] > 0.05 and row["p_signed_rank"] < 0.05
    assert bool(row["rank_disagrees"]) and not bool(row["disagree"])


def test_the_report_says_where_the_rank_test_disagrees() -> None:
    from analysis.sentences import _sign_flip_sentence

    scores, frame = _skewed_interaction_tests()
    agree, disagree = _sign_flip_sentence(frame)
    assert "they agree with the *F* test at α = .05 for every effect" in agree
    assert "τ: XAI × Lidar (*F* test *p* = " in disagree
    assert f"{int((scores < 0).sum())} of 24 contrasts negative" in disagree
    assert "the typical participant's contrast differs from 0, the mean not reliably" in disagree
    frame["rank_disagrees"] = False
    assert len(_sign_flip_sentence(frame)) == 1
