"""The exclusion policy: what is dropped, by which rule, always counted and reported.

Dropped by rule (not configurable): training trials, and attempts whose status
is not ``completed`` (aborted, skipped, or repeated and superseded by a later
attempt). Handled by :class:`ExclusionPolicy` (YAML file or CLI flags,
docs/analysis.md):

- ``exclude_participants``: participants removed by the experimenter, with reasons;
- ``constant_ground_truth``: trials whose ground truth is constant have no
  score; ``drop`` leaves them out of the participant's mean, ``error`` stops;
- ``incomplete_participants``: a participant without a score in every
  condition cannot enter a repeated-measures ANOVA; ``exclude`` removes them
  from that analysis (listed), ``error`` stops;
- ``not_seen_whole``: a completed trial whose drive or hold the participant did not see
  whole (out of VR or the page hidden for part of it: ``seen_drive_fraction`` or
  ``seen_hold_fraction`` below 1); ``exclude`` (the default) drops it (counted),
  ``keep`` analyses it. A trial whose fractions are unknown (recorded before the
  format had them, or by an app that reports no presence) counts as seen whole;
- ``min_trials_per_cell``: a participant x condition mean of fewer scored
  trials counts as missing (default 1: any scored trial makes a cell);
- ``attention_check``: a questionnaire block fails when, in at least
  ``min_failed_pairs`` of the item pairs (each reverse-coded item with the
  other item of its subscale), the two scored answers differ by at least
  ``max_pair_difference``; ``report`` keeps it (listed), ``exclude_block``
  drops that block's answers, ``exclude_participant`` all of the participant's;
- ``careless_responding``: the thresholds at which a block's long-string and IRV
  flag it (:mod:`analysis.careless`); reported only, never excluding.

>>> ExclusionPolicy().attention_check.action
'report'
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import pandas as pd

from analysis.careless import CarelessResponding
from analysis.errors import ExclusionPolicyError
from study.config import build, read_yaml_mapping
from study.errors import ProtocolError
from study.protocol import Questionnaire


@dataclass(frozen=True)
class ManualExclusion:
    """A participant the experimenter excludes, and why."""

    participant: str
    reason: str


@dataclass(frozen=True)
class AttentionCheck:
    """When a questionnaire block fails the reverse-coded attention check, and what follows."""

    action: Literal["report", "exclude_block", "exclude_participant"] = "report"
    max_pair_difference: int = 4
    min_failed_pairs: int = 2


@dataclass(frozen=True)
class ExclusionPolicy:
    """The configurable part of the exclusions (docs/analysis.md)."""

    exclude_participants: tuple[ManualExclusion, ...] = ()
    constant_ground_truth: Literal["drop", "error"] = "drop"
    incomplete_participants: Literal["exclude", "error"] = "exclude"
    min_trials_per_cell: int = 1
    attention_check: AttentionCheck = field(default_factory=AttentionCheck)
    not_seen_whole: Literal["exclude", "keep"] = "exclude"
    careless_responding: CarelessResponding = field(default_factory=CarelessResponding)

    def __post_init__(self) -> None:
        if self.min_trials_per_cell < 1:
            raise ExclusionPolicyError(
                f"min_trials_per_cell must be 1 or more, got {self.min_trials_per_cell}"
            )
        check = self.attention_check
        if check.max_pair_difference < 1 or check.min_failed_pairs < 1:
            raise ExclusionPolicyError(
                "attention_check: max_pair_difference and min_failed_pairs must be >= 1"
            )
        careless = self.careless_responding
        if careless.min_longstring < 2 or careless.max_irv < 0:
            raise ExclusionPolicyError(
                "careless_responding: min_longstring must be >= 2 and max_irv >= 0, got "
                f"{careless.min_longstring} and {careless.max_irv}"
            )


def load_exclusion_policy(path: str | Path) -> ExclusionPolicy:
    """Read an exclusion policy from YAML; mistakes name the file and key."""
    try:
        return build(ExclusionPolicy, read_yaml_mapping(Path(path)), file=str(path))
    except ProtocolError as exc:
        raise ExclusionPolicyError(str(exc)) from exc
    except ExclusionPolicyError as exc:
        raise ExclusionPolicyError(f"{path}: {exc}") from exc


def with_overrides(
    policy: ExclusionPolicy,
    *,
    exclude: tuple[str, ...] = (),
    attention_action: str | None = None,
    incomplete: str | None = None,
    constant_ground_truth: str | None = None,
    min_trials_per_cell: int | None = None,
) -> ExclusionPolicy:
    """``policy`` with CLI flags applied on top (flags win)."""
    manual = policy.exclude_participants + tuple(
        ManualExclusion(p, "excluded on the command line") for p in exclude
    )
    attention = policy.attention_check
    if attention_action is not None:
        attention = replace(attention, action=attention_action)  # type: ignore[arg-type]
    return replace(
        policy,
        exclude_participants=manual,
        attention_check=attention,
        incomplete_participants=incomplete or policy.incomplete_participants,  # type: ignore[arg-type]
        constant_ground_truth=constant_ground_truth or policy.constant_ground_truth,  # type: ignore[arg-type]
        min_trials_per_cell=min_trials_per_cell or policy.min_trials_per_cell,
    )


@dataclass(frozen=True)
class Exclusion:
    """One reported exclusion: what was dropped, whose, why and how much."""

    stage: str
    participant: str
    reason: str
    count: int


def exclusion_frame(exclusions: list[Exclusion]) -> pd.DataFrame:
    """Exclusions as a frame with columns stage, participant, reason, count."""
    return pd.DataFrame(
        [vars(e) for e in exclusions], columns=["stage", "participant", "reason", "count"]
    )


def attention_pairs(questionnaire: Questionnaire) -> list[tuple[str, str]]:
    """(item, reverse-coded item) pairs: each reverse-coded item with its subscale partner(s)."""
    reverse = set(questionnaire.reverse_coded)
    pairs = []
    for subscale in questionnaire.subscales:
        for reversed_item in (i for i in subscale.items if i in reverse):
            pairs += [(i, reversed_item) for i in subscale.items if i not in reverse]
    return pairs


def attention_failures(
    scored: pd.DataFrame, questionnaire: Questionnaire, check: AttentionCheck
) -> pd.DataFrame:
    """Blocks failing the attention check: participant, block, condition, failed_pairs.

    ``scored`` is the questionnaire frame with the ``score`` column (after reverse coding).
    """
    wide = scored.pivot_table(
        index=["participant", "block", "condition"], columns="item", values="score", aggfunc="first"
    )
    pairs = attention_pairs(questionnaire)
    failed = sum(
        ((wide[a] - wide[b]).abs() >= check.max_pair_difference).astype(int)
        for a, b in pairs
        if a in wide and b in wide
    )
    if isinstance(failed, int):
        return pd.DataFrame(columns=["participant", "block", "condition", "failed_pairs"])
    result = failed.rename("failed_pairs").reset_index()
    return result[result["failed_pairs"] >= check.min_failed_pairs].reset_index(drop=True)
