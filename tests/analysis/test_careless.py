"""Long-string and IRV: their definitions, the straight-lining the attention check misses,
and that they are reported without excluding anyone."""

from __future__ import annotations

import itertools
import statistics
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.careless import (
    QUALITY_COLUMNS,
    CarelessResponding,
    irv,
    longest_run,
    response_quality,
)
from analysis.errors import ExclusionPolicyError
from analysis.exclusions import AttentionCheck, ExclusionPolicy, attention_failures
from analysis.loading import load_study
from analysis.pipeline import analyse
from analysis.questionnaire import score_answers
from study.protocol import load_protocol
from tests.analysis.helpers import questionnaire_block

PROTOCOL = load_protocol()
Q = PROTOCOL.questionnaire


@pytest.mark.parametrize("seed", range(20))
def test_indices_equal_their_textbook_definitions(seed: int) -> None:
    # long-string: the longest group of equal neighbours; IRV: the sample SD (statistics)
    answers = [float(a) for a in np.random.default_rng(seed).integers(3, 6, 8)]
    assert longest_run(answers) == max(len(list(g)) for _, g in itertools.groupby(answers))
    assert irv(answers) == pytest.approx(statistics.stdev(answers), rel=1e-12)


def test_a_missing_answer_breaks_a_run_and_is_left_out_of_irv() -> None:
    assert longest_run([4, 4, float("nan"), 4, 4]) == 2
    assert irv([4, 5, float("nan")]) == pytest.approx(statistics.stdev([4, 5]))
    assert np.isnan(irv([4, float("nan")]))


def _no_failures() -> pd.DataFrame:
    return pd.DataFrame(columns=["participant", "block"])


def _scored(*blocks: pd.DataFrame) -> pd.DataFrame:
    return score_answers(pd.concat(blocks, ignore_index=True), Q)


def test_mid_scale_straight_lining_passes_the_attention_check_but_is_flagged() -> None:
    scored = _scored(
        questionnaire_block("P001", 1, [6, 2, 6, 2, 5, 3, 4, 6]),  # attentive
        questionnaire_block("P002", 1, [4] * 8),  # the scale's middle throughout
        questionnaire_block("P003", 1, [7] * 8),  # extreme straight-lining
        questionnaire_block("P004", 1, [5, 3, 4, 4, 4, 4, 4, 4]),  # a run of 6 at the end
    )
    attention = attention_failures(scored, Q, AttentionCheck())
    assert attention["participant"].tolist() == ["P003"]  # the check misses P002
    quality = response_quality(scored, Q, CarelessResponding(), attention).set_index("participant")
    assert quality.columns.tolist() == QUALITY_COLUMNS[1:]
    assert quality["longstring"].to_dict() == {"P001": 1, "P002": 8, "P003": 8, "P004": 6}
    assert quality.loc["P002", "irv"] == 0.0 and quality.loc["P003", "irv"] == 0.0
    assert quality["longstring_flag"].to_dict() == {
        "P001": False,
        "P002": True,
        "P003": True,
        "P004": True,
    }
    assert quality["irv_flag"].to_dict() == {
        "P001": False,
        "P002": True,
        "P003": True,
        "P004": False,  # SD 0.53: a run, not a flat block
    }
    assert quality["attention_failed"].to_dict() == {
        "P001": False,
        "P002": False,
        "P003": True,
        "P004": False,
    }


def test_runs_follow_the_protocols_item_order_not_the_rows() -> None:
    answers = questionnaire_block("P001", 1, [4, 4, 4, 4, 2, 6, 2, 6])
    shuffled = answers.sample(frac=1.0, random_state=3)
    quality = response_quality(_scored(shuffled), Q, CarelessResponding(), _no_failures())
    assert quality["longstring"].tolist() == [4]


def test_thresholds_come_from_the_policy_and_bad_ones_are_refused() -> None:
    scored = _scored(questionnaire_block("P001", 1, [5, 3, 4, 4, 4, 4, 4, 4]))
    strict = CarelessResponding(min_longstring=7, max_irv=0.6)
    quality = response_quality(scored, Q, strict, _no_failures())
    assert quality[["longstring_flag", "irv_flag"]].values.tolist() == [[False, True]]
    with pytest.raises(ExclusionPolicyError, match="min_longstring"):
        ExclusionPolicy(careless_responding=CarelessResponding(min_longstring=1))


def test_a_policy_file_sets_the_thresholds(tmp_path: Path) -> None:
    from analysis.exclusions import load_exclusion_policy

    path = tmp_path / "policy.yaml"
    path.write_text("careless_responding: {min_longstring: 5, max_irv: 0.25}\n", "utf-8")
    assert load_exclusion_policy(path).careless_responding == CarelessResponding(5, 0.25)
    path.write_text("careless_responding: {max_irv: low}\n", "utf-8")
    with pytest.raises(ExclusionPolicyError, match=r"careless_responding\.max_irv"):
        load_exclusion_policy(path)


@pytest.mark.slow
def test_flagged_blocks_are_reported_and_nothing_is_excluded(tmp_path: Path) -> None:
    from analysis.sections import robustness_tables
    from analysis.sentences import results_sentences
    from analysis.synthetic import SyntheticEffects, write_synthetic_study

    effects = SyntheticEffects(mid_scale_block_rate=0.3)
    study = write_synthetic_study(tmp_path, 6, seed=4, effects=effects, with_steps=False)
    results = analyse(load_study(study), PROTOCOL, ExclusionPolicy())
    quality = results.response_quality
    assert len(quality) == 6 * 4
    flat = quality[quality["irv"] == 0.0]
    assert len(flat) >= 2, "the mid-scale blocks"
    assert flat["longstring_flag"].all() and (flat["longstring"] == 8).all()
    assert not flat["attention_failed"].any()  # the attention check cannot see them
    assert (
        results.exclusions.empty
        or not results.exclusions["reason"].str.contains("long-string|IRV").any()
    )
    assert all(a.n == 6 for a in results.questionnaire_anovas)
    text = " ".join(p for ps in results_sentences(results).values() for p in ps)
    first = flat.iloc[0]
    assert f"{first['participant']} block {first['block']}: long-string 8, IRV 0.00" in text
    assert "no block is excluded by them" in text
    printed = {stem: frame for stem, _, frame in robustness_tables(results)}["straight_lining"]
    assert printed["participant"].tolist() == _flagged_names(quality)
    assert set(printed.loc[printed["IRV"] == "0.00", "long-string"]) == {"8"}
    assert set(printed["attention check"]) == {"passed"}  # a mid-scale block passes it


def _flagged_names(quality: pd.DataFrame) -> list[str]:
    return quality.loc[quality["longstring_flag"] | quality["irv_flag"], "participant"].tolist()
