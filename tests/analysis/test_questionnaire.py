"""Reverse coding, SIPA, Cronbach's alpha and the attention check on hand-built frames."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.exclusions import AttentionCheck, attention_failures, attention_pairs
from analysis.questionnaire import cronbach_alpha, scale_scores, score_answers
from study.protocol import load_protocol
from tests.analysis.helpers import questionnaire_block

Q = load_protocol().questionnaire
SIPA = ("Q1", "Q2", "Q3", "Q4", "Q5", "Q6")


def test_reverse_coding_and_sipa_mean_by_hand() -> None:
    answers = questionnaire_block("P001", 1, [7, 2, 6, 1, 5, 3, 4, 6])
    scored = score_answers(answers, Q)
    # Q2, Q4, Q6 are reverse-coded: 8 - 2 = 6, 8 - 1 = 7, 8 - 3 = 5
    assert scored["score"].tolist() == [7, 6, 6, 7, 5, 5, 4, 6]
    assert scored["reverse_coded"].tolist() == [False, True, False, True, False, True, False, False]
    sipa = scale_scores(scored, SIPA, "SIPA")
    assert sipa["SIPA"].tolist() == [pytest.approx((7 + 6 + 6 + 7 + 5 + 5) / 6)]


def test_a_block_missing_an_item_has_no_sipa_score() -> None:
    answers = questionnaire_block("P001", 1, [7, 2, 6, 1, 5, 3, 4, 6]).iloc[1:]
    assert np.isnan(scale_scores(score_answers(answers, Q), SIPA, "SIPA")["SIPA"].iloc[0])


def test_cronbach_alpha_matches_its_formula() -> None:
    # Source: alpha = k / (k - 1) * (1 - sum of item variances / variance of the sum).
    rng = np.random.default_rng(0)
    frames = [
        questionnaire_block(f"P{p:03d}", b, list(rng.integers(1, 8, 8)))
        for p in range(1, 7)
        for b in (1, 2)
    ]
    scored = score_answers(pd.concat(frames, ignore_index=True), Q)
    wide = scored.pivot_table(index=["participant", "block"], columns="item", values="score")[
        list(SIPA)
    ]
    k = len(SIPA)
    expected = k / (k - 1) * (1 - wide.var(ddof=1).sum() / wide.sum(axis=1).var(ddof=1))
    alpha, (low, high) = cronbach_alpha(scored, SIPA)
    assert alpha == pytest.approx(expected, rel=1e-12)
    assert low < alpha < high


def test_attention_pairs_come_from_the_subscales() -> None:
    assert attention_pairs(Q) == [("Q1", "Q2"), ("Q3", "Q4"), ("Q5", "Q6")]


def test_attention_check_flags_blocks_that_agree_with_reversed_items() -> None:
    attentive = questionnaire_block("P001", 1, [6, 2, 6, 2, 5, 3, 4, 6])
    # two pairs differ by 6 after reversal
    careless = questionnaire_block("P002", 1, [7, 7, 7, 7, 6, 2, 7, 7])
    scored = score_answers(pd.concat([attentive, careless], ignore_index=True), Q)
    failures = attention_failures(scored, Q, AttentionCheck())
    assert failures[["participant", "block", "failed_pairs"]].values.tolist() == [["P002", 1, 2]]
    strict = attention_failures(scored, Q, AttentionCheck(min_failed_pairs=3))
    assert strict.empty


def test_alpha_of_a_single_block_is_nan_not_an_error() -> None:
    """Before: pingouin's assertion "At least two raters/subjects are required" stopped
    ``xvr analyze`` on a study whose only participant stopped in block 2."""
    scored = score_answers(questionnaire_block("P001", 1, [5, 2, 6, 3, 5, 2, 4, 6]), Q)
    alpha, (low, high) = cronbach_alpha(scored, SIPA)
    assert np.isnan(alpha) and np.isnan(low) and np.isnan(high)
