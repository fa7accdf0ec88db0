"""The whole analysis on a synthetic study with a known effect, and its exclusions."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from analysis.errors import DataError, ExclusionPolicyError
from analysis.exclusions import ExclusionPolicy, ManualExclusion, load_exclusion_policy
from analysis.loading import load_study
from analysis.pipeline import analyse
from study.protocol import load_protocol

from .conftest import N_PARTICIPANTS

NAN = re.compile(r"\bnan\b")
"""A NaN printed as text (the word, not the letters of "Provenance")."""

PROTOCOL = load_protocol()


def _trials_path(study: Path, participant: str) -> Path:
    return study / participant / "trials.parquet"


def _rewrite_trials(study: Path, participant: str, change) -> None:  # type: ignore[no-untyped-def]
    path = _trials_path(study, participant)
    pq.write_table(change(pq.read_table(path)), path)


@pytest.mark.slow
def test_known_xai_effect_is_found(synthetic_study: Path) -> None:
    results = analyse(load_study(synthetic_study), PROTOCOL, ExclusionPolicy())
    table = results.ranking_anova.table.set_index("effect")
    assert table.at["XAI", "p"] < 0.01
    assert table.at["XAI", "df2"] == N_PARTICIPANTS - 1
    by_xai = results.ranking_by_xai.set_index("level")
    assert by_xai.at[True, "M"] > by_xai.at[False, "M"] + 0.15
    assert results.ranking_anova.n == N_PARTICIPANTS
    assert [m.label for m in results.measures] == ["Q1-6: SIPA", "Q7: Trust", "Q8: Plausibility"]
    assert all(a.n == N_PARTICIPANTS for a in results.questionnaire_anovas)
    assert results.notes == ()


@pytest.mark.slow
def test_rule_based_exclusions_are_counted(synthetic_study: Path) -> None:
    data = load_study(synthetic_study)
    results = analyse(data, PROTOCOL, ExclusionPolicy())
    reasons = results.exclusions.groupby("reason")["count"].sum()
    trials = data.trials
    assert reasons["training trial (by rule)"] == (trials["phase"] == "training").sum()
    study = trials[trials["phase"] == "study"]
    assert reasons.get("attempt repeated (by rule)", 0) == (study["status"] == "repeated").sum()
    analysed = len(results.trials)
    assert analysed == (study["status"] == "completed").sum()
    assert (
        reasons.get("constant ground truth: no tau (dropped)", 0)
        == results.trials["tau"].isna().sum()
    )


@pytest.mark.slow
def test_participant_missing_a_condition_is_reported_and_left_out(study_copy: Path) -> None:
    def drop_block(table: pa.Table) -> pa.Table:
        return table.filter(pc.invert(pc.equal(table["condition"], "Lidar")))

    _rewrite_trials(study_copy, "P002", drop_block)
    results = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    assert results.ranking_anova.n == N_PARTICIPANTS - 1
    assert results.ranking_anova.table["df2"].tolist() == [N_PARTICIPANTS - 2] * 3
    row = results.exclusions[results.exclusions["stage"] == "ranking ANOVA"]
    assert row["participant"].tolist() == ["P002"]
    assert "False/True" in row["reason"].iloc[0]
    with pytest.raises(ExclusionPolicyError, match="P002 has no tau"):
        analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy(incomplete_participants="error"))


@pytest.mark.slow
def test_manual_exclusion_from_a_policy_file(synthetic_study: Path, tmp_path: Path) -> None:
    policy_file = tmp_path / "policy.yaml"
    policy_file.write_text(
        "exclude_participants:\n  - {participant: P004, reason: fell asleep}\n"
        "attention_check: {action: exclude_block}\n",
        encoding="utf-8",
    )
    policy = load_exclusion_policy(policy_file)
    assert policy.exclude_participants == (ManualExclusion("P004", "fell asleep"),)
    results = analyse(load_study(synthetic_study), PROTOCOL, policy)
    assert results.ranking_anova.n == N_PARTICIPANTS - 1
    assert "P004" not in set(results.ranking_cells["participant"])
    assert "excluded by the experimenter: fell asleep" in set(results.exclusions["reason"])


def test_malformed_policy_names_the_key(tmp_path: Path) -> None:
    policy_file = tmp_path / "policy.yaml"
    policy_file.write_text("attention_check: {action: ignore}\n", encoding="utf-8")
    with pytest.raises(ExclusionPolicyError, match=r"attention_check\.action"):
        load_exclusion_policy(policy_file)


@pytest.mark.slow
def test_recorded_tau_that_differs_is_noted(study_copy: Path) -> None:
    def corrupt(table: pa.Table) -> pa.Table:
        i = table.column_names.index("tau")
        return table.set_column(i, "tau", pc.add(table["tau"], 0.5))

    _rewrite_trials(study_copy, "P001", corrupt)
    results = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    assert any("recorded tau that differs" in note for note in results.notes)


def test_missing_column_names_file_and_column(study_copy: Path) -> None:
    _rewrite_trials(study_copy, "P003", lambda t: t.drop_columns(["ranking"]))
    with pytest.raises(DataError, match=r"P003/trials\.parquet: column 'ranking' is missing"):
        load_study(study_copy)


def test_a_ranking_that_is_not_a_permutation_names_the_trial(study_copy: Path) -> None:
    def duplicate_first(table: pa.Table) -> pa.Table:
        rankings = table["ranking"].to_pylist()
        rankings[5] = [rankings[5][0]] * 5
        i = table.column_names.index("ranking")
        return table.set_column(
            i, "ranking", pa.array(rankings, table.schema.field("ranking").type)
        )

    _rewrite_trials(study_copy, "P005", duplicate_first)
    with pytest.raises(DataError, match=r"participant P005 trial .* not a permutation"):
        analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())


def test_a_malformed_event_log_is_reported(study_copy: Path) -> None:
    path = study_copy / "P006" / "events.parquet"
    pq.write_table(pq.read_table(path).drop_columns(["payload"]), path)
    with pytest.raises(DataError, match=r"P006/events\.parquet: column 'payload' is missing"):
        load_study(study_copy)


def test_table_part_folders_read_like_single_files(study_copy: Path) -> None:
    single = load_study(study_copy).trials
    path = _trials_path(study_copy, "P001")
    table = pq.read_table(path)
    (study_copy / "P001" / "trials").mkdir()
    pq.write_table(table.slice(0, 20), study_copy / "P001" / "trials" / "part-1.parquet")
    pq.write_table(table.slice(20), study_copy / "P001" / "trials" / "part-2.parquet")
    path.unlink()
    parts = load_study(study_copy).trials
    key = ["participant", "phase", "trial_index", "attempt"]
    ordered = [
        f.sort_values(key)[["tau", "ranking"]].reset_index(drop=True) for f in (parts, single)
    ]
    pd.testing.assert_frame_equal(ordered[0], ordered[1])


def test_condition_flags_that_contradict_the_protocol_are_an_error(study_copy: Path) -> None:
    def flip_xai(table: pa.Table) -> pa.Table:
        i = table.column_names.index("xai")
        return table.set_column(i, "xai", pc.invert(table["xai"]))

    _rewrite_trials(study_copy, "P007", flip_xai)
    with pytest.raises(DataError, match=r"participant P007 condition .* is recorded with xai="):
        analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())


def test_an_item_answered_twice_in_a_block_is_an_error(study_copy: Path) -> None:
    path = study_copy / "P008" / "questionnaire.parquet"
    table = pq.read_table(path)
    pq.write_table(pa.concat_tables([table, table.slice(0, 1)]), path)
    with pytest.raises(DataError, match="P008 answered Q1 of block 1 more than once"):
        analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())


@pytest.mark.slow
def test_ground_truth_that_differs_from_the_last_step_is_noted(study_copy: Path) -> None:
    def shuffle_truth(table: pa.Table) -> pa.Table:
        values = table["importance"].to_pylist()
        values[10] = list(reversed(values[10]))
        i = table.column_names.index("importance")
        return table.set_column(i, "importance", pa.array(values, pa.list_(pa.float64())))

    clean = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    assert not any("last recorded step" in n for n in clean.notes)
    _rewrite_trials(study_copy, "P002", shuffle_truth)
    results = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    assert any(n.startswith("1 trial(s) have a recorded ground truth") for n in results.notes)


@pytest.mark.slow
def test_attention_check_policy_reports_or_drops_failing_blocks(tmp_path: Path) -> None:
    from analysis.exclusions import AttentionCheck
    from analysis.synthetic import SyntheticEffects, write_synthetic_study

    effects = SyntheticEffects(
        inattentive_block_rate=0.5, sipa=dict.fromkeys(("None", "XAI", "Lidar", "XAI+Lidar"), 6.5)
    )
    study = write_synthetic_study(tmp_path, 6, seed=2, effects=effects, with_steps=False)
    data = load_study(study)
    kept = analyse(data, PROTOCOL, ExclusionPolicy())
    failing = set(kept.attention["participant"])
    assert failing, "the inattentive blocks should fail the check"
    assert all(a.n == 6 for a in kept.questionnaire_anovas)
    reasons = kept.exclusions[kept.exclusions["stage"] == "questionnaire"]
    assert set(reasons["participant"]) == failing
    assert reasons["reason"].str.endswith(": kept").all()

    dropped = analyse(
        data, PROTOCOL, ExclusionPolicy(attention_check=AttentionCheck(action="exclude_block"))
    )
    sipa = dropped.questionnaire_anovas[0]
    assert sipa.n == 6 - len(failing)
    assert set(sipa.incomplete["participant"]) == failing

    # the sensitivity table puts both analyses side by side, whichever the policy chose
    assert kept.sensitivity_actions == ("report", "exclude_block")
    assert dropped.sensitivity_actions == ("exclude_block", "report")
    for results, other in ((kept, dropped), (dropped, kept)):
        a, b = results.sensitivity_actions
        table = results.sensitivity.set_index(["measure", "predictor"])
        for measure, mine, theirs in zip(
            results.measures, results.questionnaire_anovas, other.questionnaire_anovas, strict=True
        ):
            for effect, f_mine, f_theirs, n in zip(
                mine.table["effect"], mine.table["F"], theirs.table["F"], [mine.n] * 3, strict=True
            ):
                row = table.loc[(measure.label, effect)]
                assert row[f"F_{a}"] == pytest.approx(f_mine, rel=1e-12)
                assert row[f"F_{b}"] == pytest.approx(f_theirs, rel=1e-12)
                assert row[f"N_{a}"] == n and row[f"N_{b}"] == theirs.n


@pytest.mark.slow
def test_cells_with_too_few_scored_trials_count_as_missing(synthetic_study: Path) -> None:
    data = load_study(synthetic_study)
    results = analyse(data, PROTOCOL, ExclusionPolicy(min_trials_per_cell=12))
    cells = analyse(data, PROTOCOL, ExclusionPolicy()).ranking_cells
    thin = set(cells.loc[cells["n_trials"] < 12, "participant"])
    assert thin, "some cells of the synthetic study lose trials (repeats, constant truth)"
    assert results.ranking_anova.n == N_PARTICIPANTS - len(thin)
    reasons = results.exclusions[results.exclusions["stage"] == "ranking"]
    assert set(reasons["participant"]) == thin
    assert set(results.ranking_anova.incomplete["participant"]) == thin


def test_impossible_policy_values_are_refused(tmp_path: Path) -> None:
    policy_file = tmp_path / "policy.yaml"
    policy_file.write_text("min_trials_per_cell: 0\n", encoding="utf-8")
    with pytest.raises(
        ExclusionPolicyError, match=r"policy\.yaml: min_trials_per_cell must be 1 or more"
    ):
        load_exclusion_policy(policy_file)


@pytest.mark.slow
def test_a_session_that_did_not_complete_is_named_in_the_notes(study_copy: Path) -> None:
    import json

    session_file = study_copy / "P002" / "session.json"
    session = json.loads(session_file.read_text())
    session["status"] = "aborted"  # e.g. the participant stopped after the first block
    session_file.write_text(json.dumps(session))
    results = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    assert [n for n in results.notes if "session" in n and "P002" in n] == [
        "P002: session aborted; what it recorded is analysed, "
        "and the conditions it lacks are listed under exclusions"
    ]
    assert not any("P001: session" in n for n in results.notes)


def _pilot(tmp_path: Path, n: int, conditions: tuple[str, ...]) -> Path:
    """A pilot of ``n`` participants who ran only ``conditions`` (a half-finished session)."""
    from analysis.synthetic import write_synthetic_study

    study = write_synthetic_study(tmp_path / "raw", n, seed=3)
    for folder in sorted(study.iterdir()):
        for name in ("trials", "questionnaire", "steps"):
            path = folder / f"{name}.parquet"
            table = pq.read_table(path)
            keep = pc.is_in(table["condition"], value_set=pa.array(list(conditions)))
            if name == "trials":
                keep = pc.or_(keep, pc.equal(table["phase"], "training"))
            pq.write_table(table.filter(keep), path)
    return study


@pytest.mark.slow
def test_a_pilot_with_two_of_four_conditions_gets_everything_but_the_anova(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from study.cli import main

    study = _pilot(tmp_path, 1, ("None", "XAI"))
    out = tmp_path / "out"
    assert main(["analyze", str(study), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr()
    assert "ranking ANOVA not run (0 participant(s) with every condition" not in printed.out
    assert "ranking ANOVA not run (0 complete participant(s), needs 2)" in printed.out
    assert "P001 lacks Lidar, XAI+Lidar" in printed.err
    assert "the rmANOVA needs at least 2 complete participants" in printed.err
    scores = pd.read_csv(out / "trial_scores.csv", keep_default_na=False, na_values=[""])
    assert set(scores["condition"]) == {"None", "XAI"} and len(scores) > 0
    described = pd.read_csv(out / "descriptives_ranking.csv", keep_default_na=False, na_values=[""])
    assert described.set_index("condition")["n"].to_dict() == {
        "None": 1,
        "XAI": 1,
        "Lidar": 0,
        "XAI+Lidar": 0,
    }
    assert described["M"].notna().sum() == 2
    for figure in ("ranking", "survey"):
        assert (out / "figures" / f"{figure}.png").stat().st_size > 0
    results = (out / "results.md").read_text(encoding="utf-8")
    assert "The ranking rmANOVA was not run: 0 participant(s) with every condition" in results
    assert not NAN.search(results)
    assert (out / "report.pdf").stat().st_size > 0


@pytest.mark.slow
def test_participants_whose_data_lack_a_level_are_not_taken_for_complete(tmp_path: Path) -> None:
    """Before: with every participant missing the Lidar blocks, the data had one Lidar level
    only and 3 participants counted as having every condition."""
    study = _pilot(tmp_path, 3, ("None", "XAI"))
    results = analyse(load_study(study), PROTOCOL, ExclusionPolicy())
    assert not results.ranking_anova.ran
    assert results.ranking_anova.n == 0
    assert sorted(results.ranking_anova.incomplete["participant"]) == ["P001", "P002", "P003"]
    assert results.ranking_by_condition.set_index("condition").at["XAI", "n"] == 3


@pytest.mark.slow
def test_alpha_uses_every_block_of_the_analysed_participants_and_per_condition(
    synthetic_study: Path,
) -> None:
    import pingouin as pg

    from analysis.questionnaire import score_answers

    data = load_study(synthetic_study)
    results = analyse(data, PROTOCOL, ExclusionPolicy())
    scored = score_answers(data.questionnaire, PROTOCOL.questionnaire)
    sipa = scored[scored["item"].isin(["Q1", "Q2", "Q3", "Q4", "Q5", "Q6"])]
    wide = sipa.pivot_table(index=["participant", "block"], columns="item", values="score")
    assert results.alpha[0] == pytest.approx(pg.cronbach_alpha(wide)[0], abs=1e-12)
    by_condition = results.alpha_by_condition.set_index("condition")
    for condition, rows in sipa.groupby("condition"):
        block = rows.pivot_table(index="participant", columns="item", values="score")
        assert by_condition.at[condition, "alpha"] == pytest.approx(
            pg.cronbach_alpha(block)[0], abs=1e-12
        )
        assert by_condition.at[condition, "n"] == N_PARTICIPANTS
