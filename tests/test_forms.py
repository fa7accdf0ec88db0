"""One check of form answers, and the same words from the live session and the recorder."""

from __future__ import annotations

from typing import Any

import pytest

from study.forms import demographics_problem, freeform_problem, questionnaire_problem
from study.protocol import load_protocol

PROTOCOL = load_protocol()


def good_demographics() -> dict[str, Any]:
    answers: dict[str, Any] = {}
    for f in PROTOCOL.demographics:
        answers[f.id] = f.min if f.type == "integer" else (f.choices or ("text",))[0]
    return answers


def test_acceptable_answers_pass_every_form() -> None:
    assert demographics_problem(good_demographics(), PROTOCOL.demographics) is None
    items = dict.fromkeys(PROTOCOL.questionnaire.item_ids, PROTOCOL.questionnaire.scale.max)
    assert questionnaire_problem(items, PROTOCOL.questionnaire) is None
    assert freeform_problem({q.id: "" for q in PROTOCOL.freeform}, PROTOCOL.freeform) is None


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"age": 17}, "age must be an integer from 18 to 99, got 17"),
        ({"age": True}, "age must be an integer from 18 to 99, got True"),
        ({"age": "30"}, "age must be an integer from 18 to 99, got '30'"),
        ({"gender": "robot"}, "gender must be one of"),
        ({"shoe_size": 42}, "answer every field once: missing [], unknown ['shoe_size']"),
    ],
)
def test_demographics_problems_name_the_field(change: dict[str, Any], words: str) -> None:
    problem = demographics_problem({**good_demographics(), **change}, PROTOCOL.demographics)
    assert problem is not None and words in problem


def test_questionnaire_problems_name_the_item_and_the_scale() -> None:
    q = PROTOCOL.questionnaire
    first = q.item_ids[0]
    full = dict.fromkeys(q.item_ids, q.scale.min)
    scale = f"{q.scale.min}-{q.scale.max}"
    for wrong in (q.scale.max + 1, 2.5, False):
        problem = questionnaire_problem({**full, first: wrong}, q)
        assert problem == f"item {first} must be an integer on the scale {scale}, got {wrong!r}"
    missing = questionnaire_problem({k: v for k, v in full.items() if k != first}, q)
    assert missing == f"answer every item once: missing [{first!r}], unknown []"


def test_freeform_answers_are_texts() -> None:
    answers: dict[str, Any] = {q.id: "x" for q in PROTOCOL.freeform}
    answers[PROTOCOL.freeform[0].id] = 3
    assert freeform_problem(answers, PROTOCOL.freeform) == (
        f"{PROTOCOL.freeform[0].id} must be a text, got 3"
    )


LONGEST = {
    "ascii": "a" * 8_000,
    "cjk": "\u4e2d" * 2_666 + "ab",  # 3 bytes each in UTF-8
    "line breaks": "a\n" * 2_666 + "ab",  # a line break is 2 bytes in the frame
}


@pytest.mark.parametrize("text", LONGEST.values(), ids=LONGEST.keys())
def test_a_freeform_answer_is_limited_in_bytes_and_every_one_at_the_limit_fits_a_frame(
    text: str,
) -> None:
    import json

    from study.forms import MAX_ANSWER_BYTES, answer_bytes
    from study.sansio.codec import MAX_FRAME_BYTES, Codec, ProtocolViolation

    assert answer_bytes(text) == MAX_ANSWER_BYTES
    answers = {q.id: text for q in PROTOCOL.freeform}
    assert freeform_problem(answers, PROTOCOL.freeform) is None
    frame = json.dumps({"type": "freeform", "seq": 190, "answers": answers}, ensure_ascii=False)
    assert len(frame.encode("utf-8")) <= MAX_FRAME_BYTES
    decoded = Codec(rays=360, range_m=6.0).decode(frame)
    assert not isinstance(decoded, ProtocolViolation), decoded
    longer = {**answers, PROTOCOL.freeform[0].id: text + "x"}
    problem = freeform_problem(longer, PROTOCOL.freeform)
    assert problem == (
        f"the answer to {PROTOCOL.freeform[0].id} is 8001 bytes long; "
        "shorten it to at most 8000 bytes"
    )
