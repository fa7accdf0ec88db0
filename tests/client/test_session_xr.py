"""A participant in the emulated Quest 3 plays the shipped study; the data holds what they did.

One test is the whole session of the shipped study (training, 48 study trials, four
questionnaires, demographics and freeform on the 2-D page) against ``xvr serve``'s server
with the robot at 10x (``--clock-speed 10``: the protocol's faster clock, never fewer
frames). The emulated headset's display is 320 x 200 CSS pixels: headless Chromium renders
in software, and the smaller display halves the time per frame without changing anything
the client computes. The client's own figures (frame work, state -> step round trip) are
written to ``tests/artifacts/client/shipped-session-stats.json`` for the docs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.client.harness import ClientStudy, Quest, check_recorded, play_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(1500)]

SMALL_DISPLAY = {"width": 320, "height": 200}


def test_the_shipped_study_in_the_emulated_quest(
    shipped_study: ClientStudy, open_quest: Callable[..., Quest], artifacts: Path
) -> None:
    quest = open_quest(shipped_study.page_url(), display=SMALL_DISPLAY, shots=False)
    quest.wait_phase("paused")
    shipped_study.confirm_consent()
    played = play_until(quest, lambda q, p: False)
    assert quest.phase == "done", quest.diagnosis()
    stats = quest.hooks("stats()")
    load = os.getloadavg()
    (artifacts / "shipped-session-stats.json").write_text(
        json.dumps({"load_average_at_end": load, **stats}, indent=2) + "\n"
    )
    shipped_study.stop()
    check_recorded(shipped_study.data_dir / "clienttest" / "P001", played)
    study_trials = [label for label, _ in played.rankings if label.startswith("B")]
    training = [label for label, _ in played.rankings if label.startswith("T")]
    assert len(set(study_trials)) == 48 and len(set(training)) == 2, played.rankings.keys()
    assert sorted(played.questionnaires) == [1, 2, 3, 4]
    assert all(len(answers) == 8 for answers in played.questionnaires.values())
    assert played.demographics and played.freeform
    assert quest.hooks("mode") == "xr"
