"""A participant in the emulated Quest 3 plays a session; the recorded data holds what they did."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from study.recording.reader import read_table
from tests.client.harness import ClientStudy, Played, Quest, play_until

pytestmark = [
    pytest.mark.network,
    pytest.mark.slow,
    pytest.mark.skipif(
        os.environ.get("XVR_CLIENT_E2E") != "1",
        reason="opt-in (XVR_CLIENT_E2E=1): a short session in the emulated Quest 3 took more "
        "than 8 min on the 2 shared cores under load (software-rendered XR frames at ~4 Hz, "
        "step round trips ~1 s), too long for make test's budget until it is made lighter",
    ),
]


def check_recorded(folder: Path, played: Played) -> None:
    """Every ranking and answer the test gave is recorded exactly once, as given."""
    trials = read_table(folder, "trials").to_pylist()
    completed = {
        (t["phase"], t["trial_index"], t["attempt"]): t for t in trials if t["ranking"] is not None
    }
    by_id: dict[tuple[str, int], list[str]] = {}
    for t in trials:
        if t["ranking"] is not None:
            label = (
                f"T{t['trial_index']}"
                if t["phase"] == "training"
                else (f"B{t['block']}-T{t['trial_in_block']:02d}")
            )
            assert (label, t["attempt"]) not in by_id, f"{label} recorded twice"
            by_id[(label, t["attempt"])] = list(t["ranking"])
    assert by_id == played.rankings
    assert len(completed) == len(played.rankings)
    answers = read_table(folder, "questionnaire").to_pylist()
    recorded = {}
    for row in answers:
        key = (row["block"], row["item"])
        assert key not in recorded, f"questionnaire {key} recorded twice"
        recorded[key] = row["answer"]
    expected = {
        (b, item): v for b, items in played.questionnaires.items() for item, v in items.items()
    }
    assert recorded == expected
    demographics = {r["field"]: r["value"] for r in read_table(folder, "demographics").to_pylist()}
    assert demographics == {k: str(v) for k, v in played.demographics.items()}
    freeform = read_table(folder, "freeform").to_pylist()
    assert {r["question"]: r["answer"] for r in freeform} == played.freeform
    assert len(freeform) == len(played.freeform)
    session = json.loads((folder / "session.json").read_text())
    assert session["status"] == "completed"


def test_short_session_in_the_emulated_quest(
    short_study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    quest = open_quest(short_study.page_url())
    quest.wait_phase("paused")
    quest.shot("consent-wait")
    short_study.confirm_consent()
    played = play_until(quest, lambda q, p: False)
    assert quest.phase == "done"
    check_recorded(short_study.data_dir / "clienttest" / "P001", played)
