"""The whole analysis of one study, as a pure function of the loaded data.

:func:`analyse` applies the exclusions, scores every trial, runs the ranking
rmANOVA (Table I) and the questionnaire rmANOVAs (Table II), and collects the
descriptives, reliability, demographics and freeform answers into
:class:`Results`. Writing them out is :mod:`analysis.outputs`'s job.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from analysis.anova import MIN_COMPLETE_PARTICIPANTS, AnovaResult, rm_anova_two_way
from analysis.apa import ALPHA
from analysis.checks import event_log_problems, timestamp_violations, violation_notes
from analysis.demographics import demographics_summary, freeform_answers
from analysis.errors import DataError, ExclusionPolicyError, TooFewParticipantsError
from analysis.exclusions import (
    AttentionCheck,
    Exclusion,
    ExclusionPolicy,
    attention_failures,
    exclusion_frame,
)
from analysis.loading import StudyData
from analysis.questionnaire import (
    cronbach_alpha,
    item_scores,
    scale_items,
    scale_scores,
    score_answers,
)
from analysis.ranking import cell_means, ranks_from_rankings
from analysis.robustness import (
    MIXED_MODEL_MAX_TRIALS,
    MixedModelResult,
    mean_ci,
    mixed_model,
    mixed_model_frame,
    simple_effects,
    wide_cells,
    wilcoxon_contrasts,
)
from study.protocol import Protocol, Questionnaire
from study.scoring import ranking_taus

TAU_TOLERANCE = 1e-9
BOUNDARY_WARNINGS = ("on the boundary", "Hessian matrix")
"""statsmodels' warnings when a variance component is estimated at 0; the results sentence
says so, so they are not repeated as notes."""
DEGENERATE_F = 1e10
"""An F above this comes from an error variance that is 0 up to rounding (a pilot of two
participants with the same contrast); the notes say so."""
LEVELS = ((False, True), (False, True))
"""The design's levels of XAI and Lidar: a participant needs all four cells."""
ATTEMPT_KEYS = ["participant", "phase", "trial_index", "attempt"]
BLOCK = ["participant", "block"]


@dataclass(frozen=True)
class Measure:
    """One rmANOVA dependent variable of Table II: its column and its label (``Q1-6: SIPA``)."""

    column: str
    label: str


@dataclass(frozen=True)
class Results:
    """Everything ``xvr analyze`` reports."""

    study: str
    n_loaded: int
    exclusions: pd.DataFrame
    trials: pd.DataFrame
    ranking_cells: pd.DataFrame
    ranking_anova: AnovaResult
    ranking_by_condition: pd.DataFrame
    ranking_by_xai: pd.DataFrame
    measures: tuple[Measure, ...]
    questionnaire_cells: pd.DataFrame
    questionnaire_anovas: tuple[AnovaResult, ...]
    questionnaire_by_condition: pd.DataFrame
    items_by_condition: pd.DataFrame
    alpha: tuple[float, tuple[float, float]]
    attention: pd.DataFrame
    demographics: pd.DataFrame
    freeform: pd.DataFrame
    notes: tuple[str, ...]
    steps: pa.Table | None
    conditions: tuple[str, ...]
    timestamps: pd.DataFrame = field(default_factory=pd.DataFrame)
    alpha_by_condition: pd.DataFrame = field(default_factory=pd.DataFrame)
    simple_effects: dict[str, pd.DataFrame] = field(default_factory=dict)
    """Measure label (``tau`` for the ranking) -> simple effects, where the interaction is
    significant."""
    sensitivity: pd.DataFrame = field(default_factory=pd.DataFrame)
    """Every questionnaire ANOVA with and without the attention-check exclusions."""
    sensitivity_actions: tuple[str, str] = ("report", "exclude_block")
    wilcoxon: pd.DataFrame = field(default_factory=pd.DataFrame)
    mixed: MixedModelResult | None = None
    attention_rule: AttentionCheck = field(default_factory=AttentionCheck)


def questionnaire_measures(protocol: Protocol) -> tuple[Measure, ...]:
    """Table II's rows: each scale (``Q1-6: SIPA``), then each item in no scale (``Q7: Trust``)."""
    q = protocol.questionnaire
    measures = [
        Measure(s.name, f"{s.items[0]}-{s.items[-1].lstrip('Q')}: {s.name}") for s in q.scales
    ]
    in_scales = {i for s in q.scales for i in s.items}
    measures += [
        Measure(item.id, f"{item.id}: {item.construct.capitalize()}")
        for item in q.items
        if item.id not in in_scales
    ]
    return tuple(measures)


def analyse(data: StudyData, protocol: Protocol, policy: ExclusionPolicy) -> Results:
    """Run the whole analysis of ``data`` under ``policy``."""
    exclusions: list[Exclusion] = []
    notes: list[str] = []
    manual = {m.participant: m.reason for m in policy.exclude_participants}
    unknown = sorted(set(manual) - set(data.participants))
    if unknown:
        raise ExclusionPolicyError(f"excluded participant(s) {unknown} are not in {data.folder}")
    exclusions += [
        Exclusion("participant", p, f"excluded by the experimenter: {r}", 1)
        for p, r in manual.items()
    ]
    kept = [p for p in data.participants if p not in manual]
    _refuse_mixed_runs(data, kept)
    notes += _unfinished_session_notes(data.sessions)

    _check_conditions("trials", data.trials, protocol)
    _check_conditions("questionnaire", data.questionnaire, protocol)
    trials = _analysed_trials(
        data.trials[data.trials["participant"].isin(kept)], policy, exclusions, notes
    )
    timestamps = timestamp_violations(
        data.trials[data.trials["participant"].isin(kept)], _kept_steps(data.steps, kept)
    )
    notes += violation_notes(timestamps)
    cells = _thin_cells_as_missing(cell_means(trials), policy.min_trials_per_cell, exclusions)
    names = {f"{c.xai}/{c.lidar}": c.name for c in protocol.conditions}
    ranking = _anova(cells, "tau", "ranking", policy, exclusions, kept, notes, names)
    analysed = list(ranking.participants) if ranking.ran else kept
    ranking_cells = cells[cells["participant"].isin(analysed)]

    q = protocol.questionnaire
    scored_all = _scored_questionnaire(data.questionnaire, q, kept, notes)
    attention = attention_failures(scored_all, q, policy.attention_check)
    scored = _apply_attention(scored_all, attention, policy, exclusions)
    measures = questionnaire_measures(protocol)
    q_cells = _questionnaire_cells(scored, protocol, measures)
    anovas = tuple(
        _anova(
            q_cells, m.column, f"questionnaire {m.label}", policy, exclusions, kept, notes, names
        )
        for m in measures
    )
    sipa_items = q.scales[0].items if q.scales else q.item_ids
    conditions = tuple(c.name for c in protocol.conditions)
    q_participants = sorted(set().union(*(a.participants for a in anovas))) or kept
    q_scored = scored[scored["participant"].isin(q_participants)]
    alpha = cronbach_alpha(q_scored, sipa_items)
    if not np.isfinite(alpha[0]):
        notes.append(
            "Cronbach's α of SIPA not computed: it needs at least 2 answered questionnaire "
            f"blocks; the analysed participants have {len(q_scored.groupby(BLOCK))}"
        )
    steps = _analysed_steps(data.steps, trials)
    if steps is not None:
        notes += _ground_truth_notes(trials, steps)
    q_analysed = q_cells[q_cells["participant"].isin(q_participants)]
    sensitivity, actions = _attention_sensitivity(
        scored_all, attention, protocol, measures, anovas, policy, kept
    )
    if ranking.ran:
        mixed, mixed_notes = _mixed_model(trials, list(ranking.participants))
        notes += mixed_notes
    else:
        mixed = None
    return Results(
        study=data.folder.name,
        n_loaded=len(data.participants),
        exclusions=exclusion_frame(exclusions),
        trials=trials,
        ranking_cells=ranking_cells,
        ranking_anova=ranking,
        ranking_by_condition=describe(ranking_cells, "tau", conditions),
        ranking_by_xai=describe_by_factor(ranking_cells, "tau", "xai"),
        measures=measures,
        questionnaire_cells=q_cells,
        questionnaire_anovas=anovas,
        questionnaire_by_condition=pd.concat(
            [
                describe(_complete(q_cells, a, kept), m.column, conditions).assign(measure=m.label)
                for m, a in zip(measures, anovas, strict=True)
            ],
            ignore_index=True,
        ),
        items_by_condition=_items_by_condition(scored, q_participants, conditions),
        alpha=alpha,
        alpha_by_condition=_alpha_by_condition(
            scored[scored["participant"].isin(q_participants)], sipa_items, conditions
        ),
        attention=attention,
        demographics=demographics_summary(
            data.demographics, protocol.demographics, sorted(set(analysed) | set(q_participants))
        ),
        freeform=freeform_answers(data.freeform, kept),
        notes=tuple(notes),
        steps=steps,
        conditions=conditions,
        timestamps=timestamps,
        simple_effects=_simple_effects(
            [("tau", ranking_cells, ranking)]
            + [
                (m.label, _complete(q_cells, a, kept), a)
                for m, a in zip(measures, anovas, strict=True)
            ]
        ),
        sensitivity=sensitivity,
        sensitivity_actions=actions,
        wilcoxon=_wilcoxon(q_analysed, q, measures, anovas),
        mixed=mixed,
        attention_rule=policy.attention_check,
    )


def describe(cells: pd.DataFrame, value: str, conditions: tuple[str, ...]) -> pd.DataFrame:
    """M, SD, SE, n and the t-based 95% CI of M across participants, per condition."""
    grouped = cells.groupby("condition", observed=True)[value]
    table = grouped.agg(M="mean", SD="std", n="count").reindex(list(conditions)).reset_index()
    table["SE"] = table["SD"] / np.sqrt(table["n"])
    bounds = [mean_ci(cells.loc[cells["condition"] == c, value]) for c in conditions]
    table["ci95_low"] = [b[0] for b in bounds]
    table["ci95_high"] = [b[1] for b in bounds]
    table["n"] = table["n"].fillna(0).astype(int)
    return table[["condition", "M", "SD", "SE", "n", "ci95_low", "ci95_high"]]


def describe_by_factor(cells: pd.DataFrame, value: str, factor: str) -> pd.DataFrame:
    """M and SD across participants of each participant's mean over the other factor's levels."""
    per_participant = cells.groupby(["participant", factor], observed=True)[value].mean()
    table = per_participant.groupby(level=factor).agg(M="mean", SD="std", n="count").reset_index()
    return table.rename(columns={factor: "level"})


def _analysed_trials(
    trials: pd.DataFrame, policy: ExclusionPolicy, exclusions: list[Exclusion], notes: list[str]
) -> pd.DataFrame:
    """Study-phase, completed attempts with a recomputed ``tau``; every drop counted."""
    for participant, count in (
        trials[trials["phase"] != "study"].groupby("participant").size().items()
    ):
        exclusions.append(
            Exclusion("trial", str(participant), "training trial (by rule)", int(count))
        )
    study = trials[trials["phase"] == "study"]
    not_done = study[study["status"] != "completed"].groupby(["participant", "status"]).size()
    for participant, status, count in not_done.reset_index().to_numpy().tolist():
        exclusions.append(
            Exclusion("trial", str(participant), f"attempt {status} (by rule)", int(count))
        )
    done = study[study["status"] == "completed"].copy()
    duplicated = done.duplicated(["participant", "trial_index"], keep=False)
    if duplicated.any():
        first = done[duplicated].iloc[0]
        raise DataError(
            f"participant {first['participant']}: trial {first['trial_index']} has more than one "
            "completed attempt; mark superseded attempts 'repeated'"
        )
    done["tau_recorded"] = done["tau"]
    done["tau"] = _recompute_tau(done)
    recorded = done["tau_recorded"].to_numpy(float)
    both = np.isfinite(recorded) & np.isfinite(done["tau"].to_numpy(float))
    differs = both & (np.abs(recorded - done["tau"].to_numpy(float)) > TAU_TOLERANCE)
    if differs.any():
        notes.append(
            f"{int(differs.sum())} trial(s) have a recorded tau that differs from the "
            "recomputed one; the recomputed tau is analysed"
        )
    constant = done[done["tau"].isna()]
    if len(constant) and policy.constant_ground_truth == "error":
        row = constant.iloc[0]
        raise ExclusionPolicyError(
            f"participant {row['participant']} trial {row['trial_index']} has a constant ground "
            "truth (no tau); set constant_ground_truth: drop to leave such trials out"
        )
    for participant, count in constant.groupby("participant").size().items():
        exclusions.append(
            Exclusion(
                "trial", str(participant), "constant ground truth: no tau (dropped)", int(count)
            )
        )
    return done.reset_index(drop=True)


def _thin_cells_as_missing(
    cells: pd.DataFrame, min_trials: int, exclusions: list[Exclusion]
) -> pd.DataFrame:
    """Cells with fewer than ``min_trials`` scored trials get a missing tau (counted)."""
    thin = cells["n_trials"] < min_trials
    for participant, count in cells[thin].groupby("participant").size().items():
        reason = f"cell(s) with fewer than {min_trials} scored trials"
        exclusions.append(Exclusion("ranking", str(participant), reason, int(count)))
    return cells.assign(tau=cells["tau"].where(~thin))


def _recompute_tau(done: pd.DataFrame) -> np.ndarray:
    if done.empty:
        return np.array([], float)
    widths = done["object_ids"].map(len)
    lengths_ok = (done["ranking"].map(lambda r: r is not None and len(r)) == widths) & (
        done["importance"].map(lambda r: r is not None and len(r)) == widths
    )
    if not lengths_ok.all() or widths.nunique() != 1:
        row = done[~lengths_ok].iloc[0] if not lengths_ok.all() else done.iloc[0]
        raise DataError(
            f"participant {row['participant']} trial {row['trial_index']}: ranking and importance "
            "must list every object of the trial, and every trial the same number of objects"
        )
    ids = np.stack(list(done["object_ids"]))
    ranks = ranks_from_rankings(np.stack(list(done["ranking"])), ids)
    bad = np.isnan(ranks).any(axis=1)
    if bad.any():
        row = done[bad].iloc[0]
        raise DataError(
            f"participant {row['participant']} trial {row['trial_index']}: ranking "
            f"{list(row['ranking'])} is not a permutation of the objects {list(row['object_ids'])}"
        )
    return ranking_taus(ranks, np.stack(list(done["importance"])).astype(float))


def _unfinished_session_notes(sessions: pd.DataFrame) -> list[str]:
    """One note per session that did not complete (aborted, or still in progress)."""
    unfinished = sessions[sessions["status"] != "completed"]
    return [
        f"{participant}: session {status.replace('_', ' ')}; what it recorded is analysed, "
        "and the conditions it lacks are listed under exclusions"
        for participant, status in unfinished[["participant", "status"]].to_numpy().tolist()
    ]


def _anova(
    cells: pd.DataFrame,
    dv: str,
    what: str,
    policy: ExclusionPolicy,
    exclusions: list[Exclusion],
    expected: list[str],
    notes: list[str],
    names: dict[str, str],
) -> AnovaResult:
    """The rmANOVA of ``dv``; a stand-in that did not run (noted) below 2 complete participants.

    ``names`` maps a cell (``False/True``: xai/lidar) to its condition name (``Lidar``).
    """
    try:
        result = rm_anova_two_way(cells, dv=dv, expected=expected, levels=LEVELS)
    except TooFewParticipantsError as exc:
        lacking = "; ".join(
            f"{p} lacks {_named(m, names)}"
            for p, m in exc.incomplete[["participant", "missing_cells"]].to_numpy().tolist()
        )
        reason = (
            f"{exc.n} participant(s) with every condition ({lacking}); the rmANOVA needs at "
            f"least {MIN_COMPLETE_PARTICIPANTS} complete participants"
        )
        result = AnovaResult.not_run(
            dv, ("XAI", "Lidar"), exc.n, exc.incomplete, reason, tuple(cells["participant"])
        )
        lacks = "the trial-level mixed model" if dv == "tau" else "the attention-check sensitivity"
        notes.append(
            f"{what} ANOVA not run: {reason}; left out with it: its Holm-adjusted p, simple "
            f"effects and {lacks}; everything else is computed"
        )
    table = result.table
    degenerate = table[table["F"] > DEGENERATE_F]["effect"].tolist() if result.ran else []
    if degenerate:
        notes.append(
            f"{what} ANOVA, {', '.join(degenerate)}: F is numerically infinite because every "
            f"participant's contrast score is the same (no error variance, N = {result.n}); "
            "its p and ηp² say nothing about an effect"
        )
    if len(result.incomplete) and policy.incomplete_participants == "error":
        first = result.incomplete.iloc[0]
        raise ExclusionPolicyError(
            f"{what}: participant {first['participant']} has no {dv} in condition(s) "
            f"{first['missing_cells']}; set incomplete_participants: exclude to leave them out"
        )
    incomplete = result.incomplete[["participant", "missing_cells", "n_missing"]]
    for participant, cells_missing, n_missing in incomplete.to_numpy().tolist():
        exclusions.append(
            Exclusion(
                f"{what} ANOVA",
                str(participant),
                f"no {dv} in xai/lidar cell(s) {cells_missing} ({_named(cells_missing, names)})",
                int(n_missing),
            )
        )
    return result


def _named(cells: str, names: dict[str, str]) -> str:
    """``False/True, True/True`` -> ``Lidar, XAI+Lidar`` (the protocol's condition names)."""
    return ", ".join(names.get(c.strip(), c.strip()) for c in cells.split(","))


def _complete(cells: pd.DataFrame, anova: AnovaResult, kept: list[str]) -> pd.DataFrame:
    """The cells of the ANOVA's participants; of every kept one when it could not run."""
    return cells[cells["participant"].isin(anova.participants if anova.ran else kept)]


def _refuse_mixed_runs(data: StudyData, kept: list[str]) -> None:
    """A kept participant whose event log shows two runs at once stops the analysis."""
    if data.events is None:
        return
    problems = event_log_problems(data.events[data.events["participant"].isin(kept)])
    if problems:
        first = next(iter(problems))
        raise DataError(
            f"{data.folder / first}: the event log holds more than one run at a time "
            f"({problems[first]}): two processes recorded this participant at once, and "
            "what they wrote may be mixed or lost. Check the folder, then leave it out with "
            f"--exclude {first}"
            + (f" (also affected: {', '.join(list(problems)[1:])})" if len(problems) > 1 else "")
        )


def _kept_steps(steps: pa.Table | None, kept: list[str]) -> pa.Table | None:
    if steps is None:
        return None
    return steps.filter(pc.is_in(steps.column("participant"), value_set=pa.array(kept)))


def _alpha_by_condition(
    scored: pd.DataFrame, items: tuple[str, ...], conditions: tuple[str, ...]
) -> pd.DataFrame:
    """Cronbach's alpha of ``items`` within each condition (one block per participant)."""
    rows = []
    for condition in conditions:
        block = scored[scored["condition"] == condition]
        n = block["participant"].nunique()
        alpha, (low, high) = (
            cronbach_alpha(block, items) if n >= 3 else (float("nan"), (float("nan"),) * 2)
        )
        rows.append(
            {"condition": condition, "alpha": alpha, "ci95_low": low, "ci95_high": high, "n": n}
        )
    return pd.DataFrame(rows)


def _simple_effects(
    analyses: list[tuple[str, pd.DataFrame, AnovaResult]],
) -> dict[str, pd.DataFrame]:
    """Simple effects of every analysis whose XAI x Lidar interaction is significant."""
    found = {}
    for label, cells, anova in analyses:
        interaction = anova.table["p"].iloc[2] if anova.ran else float("nan")
        if interaction < ALPHA:
            found[label] = simple_effects(wide_cells(cells, anova.dv))
    return found


def _wilcoxon(
    q_cells: pd.DataFrame,
    questionnaire: Questionnaire,
    measures: tuple[Measure, ...],
    anovas: tuple[AnovaResult, ...],
) -> pd.DataFrame:
    """Wilcoxon signed-rank tests per contrast for the single Likert items (Q7, Q8)."""
    scales = {s.name for s in questionnaire.scales}
    frames = [
        wilcoxon_contrasts(wide_cells(q_cells, m.column, a.participants), m.label)
        for m, a in zip(measures, anovas, strict=True)
        if m.column not in scales and a.ran
    ]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _attention_sensitivity(
    scored: pd.DataFrame,
    attention: pd.DataFrame,
    protocol: Protocol,
    measures: tuple[Measure, ...],
    anovas: tuple[AnovaResult, ...],
    policy: ExclusionPolicy,
    kept: list[str],
) -> tuple[pd.DataFrame, tuple[str, str]]:
    """Each questionnaire ANOVA as analysed beside the same ANOVA under the other action.

    Under the default ``report`` the other is ``exclude_block`` (failing blocks dropped);
    under either exclusion the other is ``report`` (every block kept).
    """
    action = policy.attention_check.action
    other: Literal["report", "exclude_block"] = "exclude_block" if action == "report" else "report"
    other_policy = replace(policy, attention_check=replace(policy.attention_check, action=other))
    other_cells = _questionnaire_cells(
        _apply_attention(scored, attention, other_policy, []), protocol, measures
    )
    rows = []
    for measure, analysed in zip(measures, anovas, strict=True):
        if not analysed.ran:
            continue
        # without a failing block both actions keep the same answers: the same ANOVA
        alternative = (
            analysed
            if attention.empty
            else _anova(
                other_cells,
                measure.column,
                f"sensitivity {measure.label}",
                other_policy,
                [],
                kept,
                [],
                {f"{c.xai}/{c.lidar}": c.name for c in protocol.conditions},
            )
        )
        for i, effect in enumerate(analysed.table["effect"]):
            a, b = analysed.table.iloc[i], alternative.table.iloc[i]
            rows.append(
                {
                    "measure": measure.label,
                    "predictor": effect,
                    f"N_{action}": analysed.n,
                    f"F_{action}": a["F"],
                    f"p_{action}": a["p"],
                    f"N_{other}": alternative.n,
                    f"F_{other}": b["F"],
                    f"p_{other}": b["p"],
                }
            )
    return pd.DataFrame(rows), (action, other)


def _mixed_model(
    trials: pd.DataFrame, participants: list[str]
) -> tuple[MixedModelResult | None, list[str]]:
    frame = mixed_model_frame(trials, participants)
    if len(frame) > MIXED_MODEL_MAX_TRIALS:
        return None, [
            f"mixed model skipped: {len(frame)} trials, more than {MIXED_MODEL_MAX_TRIALS} "
            "(statsmodels fits crossed random effects with a dense trials x trials covariance)"
        ]
    if frame["participant"].nunique() < 2 or frame["scenario"].nunique() < 2:
        return None, ["mixed model not fitted: it needs at least 2 participants and 2 scenarios"]
    try:
        result = mixed_model(frame)
    except np.linalg.LinAlgError as exc:
        return None, [f"mixed model not fitted: {exc} (a design without every condition?)"]
    return result, [
        f"mixed model: statsmodels warned: {w}"
        for w in result.warnings
        if not any(expected in w for expected in BOUNDARY_WARNINGS)
    ]


def _check_conditions(table: str, frame: pd.DataFrame, protocol: Protocol) -> None:
    """Every row's condition must be the protocol's, with the protocol's xai/lidar flags."""
    flags = {c.name: (c.xai, c.lidar) for c in protocol.conditions}
    expected = frame["condition"].map(lambda name: flags.get(name, (None, None)))
    unknown = ~frame["condition"].isin(list(flags))
    if unknown.any():
        row = frame[unknown].iloc[0]
        raise DataError(
            f"{table}: participant {row['participant']} has condition {row['condition']!r}; "
            f"the protocol's conditions are {list(flags)}"
        )
    wrong = (frame["xai"] != expected.str[0]) | (frame["lidar"] != expected.str[1])
    if wrong.any():
        row = frame[wrong].iloc[0]
        raise DataError(
            f"{table}: participant {row['participant']} condition {row['condition']} is recorded "
            f"with xai={row['xai']}, lidar={row['lidar']}; the protocol says "
            f"xai={flags[row['condition']][0]}, lidar={flags[row['condition']][1]}"
        )


def _scored_questionnaire(
    answers: pd.DataFrame, questionnaire: Questionnaire, kept: list[str], notes: list[str]
) -> pd.DataFrame:
    answers = answers[answers["participant"].isin(kept)]
    twice = answers.duplicated(["participant", "block", "item"], keep=False)
    if twice.any():
        row = answers[twice].iloc[0]
        raise DataError(
            f"questionnaire: participant {row['participant']} answered {row['item']} of block "
            f"{row['block']} more than once; keep one answer per item and block"
        )
    unknown = sorted(set(answers["item"]) - set(questionnaire.item_ids))
    if unknown:
        raise DataError(
            f"questionnaire: item(s) {unknown} are not in the protocol's "
            f"{list(questionnaire.item_ids)}; analyse with the protocol used"
        )
    scale = questionnaire.scale
    out_of_range = answers[(answers["answer"] < scale.min) | (answers["answer"] > scale.max)]
    if len(out_of_range):
        row = out_of_range.iloc[0]
        raise DataError(
            f"questionnaire: participant {row['participant']} block {row['block']} "
            f"{row['item']} answer {row['answer']} is outside {scale.min}-{scale.max}"
        )
    scored = score_answers(answers.rename(columns={"score": "score_recorded"}), questionnaire)
    differs = scored["score_recorded"] != scored["score"]
    if differs.any():
        notes.append(
            f"{int(differs.sum())} questionnaire answer(s) have a recorded score that "
            "differs from the protocol's reverse coding; the recomputed score is analysed"
        )
    return scored


def _apply_attention(
    scored: pd.DataFrame,
    failures: pd.DataFrame,
    policy: ExclusionPolicy,
    exclusions: list[Exclusion],
) -> pd.DataFrame:
    action = policy.attention_check.action
    for participant, blocks in failures.groupby("participant")["block"]:
        verdict = {
            "report": "kept",
            "exclude_block": "block(s) dropped",
            "exclude_participant": "all questionnaire answers dropped",
        }[action]
        exclusions.append(
            Exclusion(
                "questionnaire",
                str(participant),
                f"attention check failed in block(s) {sorted(blocks.tolist())}: {verdict}",
                len(blocks),
            )
        )
    if action == "exclude_block":
        failed = pd.MultiIndex.from_frame(failures[["participant", "block"]])
        keys = pd.MultiIndex.from_frame(scored[["participant", "block"]])
        return scored[~keys.isin(failed)]
    if action == "exclude_participant":
        return scored[~scored["participant"].isin(failures["participant"])]
    return scored


def _questionnaire_cells(
    scored: pd.DataFrame, protocol: Protocol, measures: tuple[Measure, ...]
) -> pd.DataFrame:
    keys = ["participant", "block", "condition", "xai", "lidar"]
    q = protocol.questionnaire
    frames = [
        scale_scores(scored, scale_items(q, m.column), m.column)
        if m.column in {s.name for s in q.scales}
        else item_scores(scored, m.column, m.column)
        for m in measures
    ]
    cells = frames[0]
    for frame in frames[1:]:
        cells = cells.merge(frame, on=keys, how="outer")
    return cells


def _items_by_condition(
    scored: pd.DataFrame, participants: list[str], conditions: tuple[str, ...]
) -> pd.DataFrame:
    """Raw answers per item x condition: M, SD, SE, n across participants (the survey figure)."""
    data = scored[scored["participant"].isin(participants)]
    grouped = data.groupby(["item", "condition"], observed=True)["answer"]
    table = grouped.agg(M="mean", SD="std", n="count").reset_index()
    table["SE"] = table["SD"] / np.sqrt(table["n"])
    table["condition"] = pd.Categorical(table["condition"], categories=list(conditions))
    return table.sort_values(["item", "condition"]).reset_index(drop=True)


def _analysed_steps(steps: pa.Table | None, trials: pd.DataFrame) -> pa.Table | None:
    """The recorded steps of the analysed attempts only."""
    if steps is None:
        return None
    analysed = _attempt_key([pa.array(trials[k]) for k in ATTEMPT_KEYS])
    keep = pc.is_in(_attempt_key([steps.column(k) for k in ATTEMPT_KEYS]), value_set=analysed)
    return steps.filter(keep)


def _ground_truth_notes(trials: pd.DataFrame, steps: pa.Table) -> list[str]:
    """Compare each trial's recorded ground truth with the importance of its last recorded step."""
    if trials.empty or not steps.num_rows or "importance" not in steps.column_names:
        return []
    step_keys = _attempt_key([steps.column(k) for k in ATTEMPT_KEYS]).to_numpy(zero_copy_only=False)
    frame = pd.DataFrame({"key": step_keys, "step": steps.column("step").to_numpy()})
    last = frame.groupby("key", sort=False)["step"].idxmax()
    halt = steps.column("importance").take(pa.array(last.to_numpy())).combine_chunks()
    recorded = np.stack(list(trials["importance"])).astype(float)
    flat = halt.flatten().to_numpy().astype(float)
    if flat.size != len(halt) * recorded.shape[1]:
        return ["the steps' importance lists do not match the trials' object counts"]
    at_halt = flat.reshape(len(halt), recorded.shape[1])
    trial_keys = _attempt_key([pa.array(trials[k]) for k in ATTEMPT_KEYS]).to_numpy(
        zero_copy_only=False
    )
    position = pd.Index(last.index).get_indexer(trial_keys)
    found = position >= 0
    same = np.isclose(recorded[found], at_halt[position[found]], atol=1e-6).all(axis=1)
    notes = []
    if (~same).any():
        notes.append(
            f"{int((~same).sum())} trial(s) have a recorded ground truth that differs from the "
            "importance of their last recorded step; tau uses the recorded one"
        )
    if (~found).any():
        notes.append(f"{int((~found).sum())} analysed trial(s) have no recorded steps")
    return notes


def _attempt_key(columns: list[pa.Array | pa.ChunkedArray]) -> pa.Array | pa.ChunkedArray:
    """One string per row identifying the attempt (vectorised in Arrow, no Python per row)."""
    as_text = [pc.cast(c, pa.string()) for c in columns]
    return pc.binary_join_element_wise(*as_text, "\x1f")


__all__ = ["Measure", "Results", "analyse", "describe", "describe_by_factor"]
