"""The analysed questionnaire answers: checked, scored, attention-checked, per cell.

Each function returns what it drops or notes beside its result;
:func:`analysis.pipeline.analyse` collects them in order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.errors import DataError
from analysis.exclusions import Exclusion, ExclusionPolicy
from analysis.questionnaire import (
    cronbach_alpha,
    item_scores,
    scale_items,
    scale_scores,
    score_answers,
)
from study.protocol import Protocol, Questionnaire


@dataclass(frozen=True)
class Measure:
    """One rmANOVA dependent variable of Table II: its column and its label (``Q1-6: SIPA``)."""

    column: str
    label: str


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


def alpha_by_condition(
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


def scored_questionnaire(
    answers: pd.DataFrame, questionnaire: Questionnaire, kept: list[str]
) -> tuple[pd.DataFrame, list[str]]:
    """The kept participants' answers, checked and scored; a note if a recorded score differs."""
    notes: list[str] = []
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
    return scored, notes


def apply_attention(
    scored: pd.DataFrame,
    failures: pd.DataFrame,
    policy: ExclusionPolicy,
) -> tuple[pd.DataFrame, list[Exclusion]]:
    """The answers the attention-check action keeps, and the failing blocks as exclusions."""
    exclusions: list[Exclusion] = []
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
        return scored[~keys.isin(failed)], exclusions
    if action == "exclude_participant":
        return scored[~scored["participant"].isin(failures["participant"])], exclusions
    return scored, exclusions


def questionnaire_cells(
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


def items_by_condition(
    scored: pd.DataFrame, participants: list[str], conditions: tuple[str, ...]
) -> pd.DataFrame:
    """Raw answers per item x condition: M, SD, SE, n across participants (the survey figure)."""
    data = scored[scored["participant"].isin(participants)]
    grouped = data.groupby(["item", "condition"], observed=True)["answer"]
    table = grouped.agg(M="mean", SD="std", n="count").reset_index()
    table["SE"] = table["SD"] / np.sqrt(table["n"])
    table["condition"] = pd.Categorical(table["condition"], categories=list(conditions))
    return table.sort_values(["item", "condition"]).reset_index(drop=True)
