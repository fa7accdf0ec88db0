"""Questionnaire scoring: reverse coding, the SIPA scale mean, Cronbach's alpha.

Reverse-coded items (Q2, Q4, Q6 in the default protocol) are scored
``min + max - answer`` (8 - x on the 1-7 scale); the SIPA score of a block is
the mean of its scored items Q1-Q6. The scale and items come from the
study protocol, never from constants here.

>>> from study.protocol import load_protocol
>>> q = load_protocol().questionnaire
>>> frame = pd.DataFrame({"participant": ["P001"] * 2, "block": [1, 1], "item": ["Q1", "Q2"],
...                       "answer": [6, 2]})
>>> score_answers(frame, q)["score"].tolist()
[6, 6]
"""

from __future__ import annotations

import pandas as pd

from study.protocol import Questionnaire

BLOCK_KEYS = ["participant", "block", "condition", "xai", "lidar"]
ALPHA_MIN_BLOCKS = 2
"""Cronbach's alpha needs at least two answered blocks (rows) to have a variance."""


def score_answers(answers: pd.DataFrame, questionnaire: Questionnaire) -> pd.DataFrame:
    """``answers`` with ``reverse_coded`` and ``score`` recomputed from the protocol."""
    reverse = answers["item"].isin(questionnaire.reverse_coded)
    raw = answers["answer"].astype(int)
    score = raw.where(~reverse, questionnaire.scale.reverse(raw))  # type: ignore[arg-type]
    return answers.assign(reverse_coded=reverse, score=score)


def scale_items(questionnaire: Questionnaire, name: str) -> tuple[str, ...]:
    """The items of the scale called ``name`` (e.g. SIPA)."""
    for scale in (*questionnaire.scales, *questionnaire.subscales):
        if scale.name == name:
            return scale.items
    names = [s.name for s in (*questionnaire.scales, *questionnaire.subscales)]
    raise KeyError(f"no scale {name!r}; the protocol has {names}")


def scale_scores(scored: pd.DataFrame, items: tuple[str, ...], name: str) -> pd.DataFrame:
    """Mean scored answer over ``items`` per participant x block, as column ``name``.

    A block missing any of the items gets NaN (a partial scale is not a scale score).
    """
    keys = [k for k in BLOCK_KEYS if k in scored]
    subset = scored[scored["item"].isin(items)]
    grouped = subset.groupby(keys, observed=True)["score"]
    result = grouped.agg(["mean", "count"]).reset_index()
    result[name] = result["mean"].where(result["count"] == len(items))
    return result[[*keys, name]]


def item_scores(scored: pd.DataFrame, item: str, name: str) -> pd.DataFrame:
    """The scored answer to one item per participant x block, as column ``name``."""
    keys = [k for k in BLOCK_KEYS if k in scored]
    subset = scored[scored["item"] == item]
    return subset[[*keys, "score"]].rename(columns={"score": name}).reset_index(drop=True)


def cronbach_alpha(
    scored: pd.DataFrame, items: tuple[str, ...]
) -> tuple[float, tuple[float, float]]:
    """Cronbach's alpha of ``items`` over all participant x block rows, with its 95 % CI.

    Computed by :func:`pingouin.cronbach_alpha` on the scored (reverse-coded) answers;
    NaN (with a NaN interval) below :data:`ALPHA_MIN_BLOCKS` blocks or 2 items, where alpha
    is undefined (a study stopped during its first blocks).
    """
    import pingouin as pg

    wide = scored[scored["item"].isin(items)].pivot_table(
        index=["participant", "block"], columns="item", values="score", aggfunc="first"
    )
    if len(wide) < ALPHA_MIN_BLOCKS or len(items) < 2 or not set(items) <= set(wide.columns):
        return float("nan"), (float("nan"), float("nan"))
    wide = wide[list(items)]
    alpha, ci = pg.cronbach_alpha(data=wide.astype(float))
    return float(alpha), (float(ci[0]), float(ci[1]))
