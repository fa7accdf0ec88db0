"""Careless-responding indices of every questionnaire block, beside the attention check.

The reverse-coded attention check (:func:`analysis.exclusions.attention_failures`)
catches a participant who gives one extreme answer to every item (raw 7s: the
reverse-coded item scores 1, its partner 7), but not one who answers 4 throughout:
after reverse coding both items score 4 and agree. Two indices of the raw answers
catch straight-lining wherever on the scale it happens:

- **long-string**: the longest run of one answer given to consecutive items, in the
  order the form shows them (the protocol's); 8 when all 8 items got one answer;
- **IRV** (intra-individual response variability): the standard deviation of the
  block's raw answers (sample SD, n - 1, as R's ``careless::irv``); 0 for one answer
  throughout.

A block is flagged when its long-string reaches :attr:`CarelessResponding.min_longstring`
or its IRV is at most :attr:`CarelessResponding.max_irv`. The flags are reported
(``response_quality.csv`` and a sentence), never used to exclude: a flag is a reason to
look at the block, and excluding on it is the experimenter's decision
(``exclude_participants`` of the exclusion policy, with the reason).

>>> longest_run([4, 4, 4, 5, 4, 4])
3
>>> round(irv([4, 4, 4, 4, 4, 4, 4, 5]), 3)
0.354
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from study.protocol import Questionnaire

QUALITY_COLUMNS = [
    "participant",
    "block",
    "condition",
    "items",
    "longstring",
    "irv",
    "attention_failed",
    "longstring_flag",
    "irv_flag",
]


@dataclass(frozen=True)
class CarelessResponding:
    """When a block's raw answers are flagged as straight-lined (reported, not excluded).

    ``min_longstring``: a run of this many identical answers in a row flags the block
    (6 of the 8 items by default: an attentive participant's answers alternate with the
    reverse-coded items). ``max_irv``: an SD of the raw answers at most this flags it
    (0.5: at most one or two answers a step away from all the others).
    """

    min_longstring: int = 6
    max_irv: float = 0.5


def longest_run(answers: Iterable[float]) -> int:
    """The longest run of equal consecutive values; a missing answer (NaN) breaks a run."""
    longest = run = 0
    previous = float("nan")
    for value in answers:
        run = run + 1 if value == previous else (0 if np.isnan(value) else 1)
        longest = max(longest, run)
        previous = value
    return longest


def irv(answers: ArrayLike) -> float:
    """The sample SD of the answered values (NaN with fewer than two)."""
    values = np.asarray(answers, float)
    values = values[np.isfinite(values)]
    return float(np.std(values, ddof=1)) if len(values) >= 2 else float("nan")


def response_quality(
    scored: pd.DataFrame,
    questionnaire: Questionnaire,
    rule: CarelessResponding,
    attention: pd.DataFrame,
) -> pd.DataFrame:
    """Long-string and IRV of every answered block, flagged by ``rule``.

    ``scored`` holds the raw ``answer`` of each item (participant, block, condition,
    item); ``attention`` the blocks failing the attention check (participant, block),
    marked in ``attention_failed``.
    """
    if scored.empty:
        return pd.DataFrame(columns=QUALITY_COLUMNS)
    wide = scored.pivot_table(
        index=["participant", "block", "condition"],
        columns="item",
        values="answer",
        aggfunc="first",
        observed=True,
    )
    shown = wide[[item for item in questionnaire.item_ids if item in wide]].to_numpy(float)
    table = wide.index.to_frame(index=False)
    table["items"] = np.isfinite(shown).sum(axis=1)
    table["longstring"] = [longest_run(row) for row in shown]
    table["irv"] = [irv(row) for row in shown]
    failed = set(zip(attention["participant"], attention["block"], strict=True))
    table["attention_failed"] = [
        (p, b) in failed for p, b in zip(table["participant"], table["block"], strict=True)
    ]
    table["longstring_flag"] = table["longstring"] >= rule.min_longstring
    table["irv_flag"] = table["irv"] <= rule.max_irv
    return table[QUALITY_COLUMNS]


__all__ = [
    "QUALITY_COLUMNS",
    "CarelessResponding",
    "irv",
    "longest_run",
    "response_quality",
]
