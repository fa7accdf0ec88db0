"""The protocol's forms answered: one check of demographics, questionnaire and freeform answers.

The live session refuses a headset's answers with the problem found here
(``invalid_answer``), and the recorder refuses to write answers with the same
problem, so a form is judged by one rule with one wording wherever it comes
from. Each function returns ``None`` for acceptable answers, else one sentence
that names the offending field and what is allowed. Pure.

>>> from study.protocol import FreeformQuestion
>>> freeform_problem({"q1": "fine"}, (FreeformQuestion("q1", "Anything else?"),)) is None
True
>>> freeform_problem({}, (FreeformQuestion("q1", "Anything else?"),))
"answer every question once (an empty text is allowed): missing ['q1'], unknown []"
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Final

from study.protocol import DemographicField, FreeformQuestion, Questionnaire

MAX_ANSWER_BYTES: Final = 8_000
"""The longest freeform answer (headset protocol, section 5): bytes of its text in the frame.

Counted as :func:`answer_bytes` does, so a CJK character counts 3 and a line break 2.
Every question at this length still fits a frame of the codec's ``MAX_FRAME_BYTES``."""


def answer_bytes(text: str) -> int:
    """Bytes ``text`` takes inside a JSON frame: UTF-8, escapes counted, quotes not.

    >>> answer_bytes("abc"), answer_bytes("\\u4e2d\\u6587"), answer_bytes("a\\nb")
    (3, 6, 4)
    """
    return len(json.dumps(text, ensure_ascii=False).encode("utf-8")) - 2


def _coverage_problem(
    answers: Mapping[str, Any], ids: Iterable[str], what: str, *, allowed: str = ""
) -> str | None:
    """Every id answered once and nothing else: the first check of every form."""
    expected = list(ids)
    missing = [i for i in expected if i not in answers]
    unknown = sorted(set(answers) - set(expected))
    if missing or unknown:
        return f"answer every {what} once{allowed}: missing {missing}, unknown {unknown}"
    return None


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def demographics_problem(
    answers: Mapping[str, Any], fields: Sequence[DemographicField]
) -> str | None:
    """Why demographics ``answers`` do not fill ``fields``: coverage, range, choice, text."""
    problem = _coverage_problem(answers, (f.id for f in fields), "field")
    if problem is not None:
        return problem
    for f in fields:
        value = answers[f.id]
        if f.type == "integer":
            low = f.min if f.min is not None else value
            high = f.max if f.max is not None else value
            if not _is_integer(value) or not low <= value <= high:
                return f"{f.id} must be an integer from {f.min} to {f.max}, got {value!r}"
        elif f.type == "choice":
            if value not in (f.choices or ()):
                return f"{f.id} must be one of {list(f.choices or ())}, got {value!r}"
        elif not isinstance(value, str):
            return f"{f.id} must be a text, got {value!r}"
    return None


def questionnaire_problem(answers: Mapping[str, Any], questionnaire: Questionnaire) -> str | None:
    """Why a block's questionnaire ``answers`` are not one integer on the scale per item."""
    problem = _coverage_problem(answers, questionnaire.item_ids, "item")
    if problem is not None:
        return problem
    scale = questionnaire.scale
    for item in questionnaire.item_ids:
        answer = answers[item]
        if not _is_integer(answer) or not scale.min <= answer <= scale.max:
            return (
                f"item {item} must be an integer on the scale {scale.min}-{scale.max}, "
                f"got {answer!r}"
            )
    return None


def freeform_problem(
    answers: Mapping[str, Any], questions: Sequence[FreeformQuestion]
) -> str | None:
    """Why freeform ``answers`` are not one text (possibly empty) per question."""
    ids = (q.id for q in questions)
    problem = _coverage_problem(answers, ids, "question", allowed=" (an empty text is allowed)")
    if problem is not None:
        return problem
    for q in questions:
        if not isinstance(answers[q.id], str):
            return f"{q.id} must be a text, got {answers[q.id]!r}"
        size = answer_bytes(answers[q.id])
        if size > MAX_ANSWER_BYTES:
            return (
                f"the answer to {q.id} is {size} bytes long; "
                f"shorten it to at most {MAX_ANSWER_BYTES} bytes"
            )
    return None
