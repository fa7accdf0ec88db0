"""A participant in desktop mode (no XR) plays a short session by mouse against the real server.

The shipped study cut to one trial per block (training, 4 trials, 4 questionnaires, the
forms), the robot at 10x. The harness looks around by dragging as a participant would: to
an object outside the 100 degree view, or aside when a panel covers it.

The recorded data must hold every ranking and answer the test clicked, exactly once.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from tests.client.harness import ClientStudy, Quest, check_recorded, play_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(900)]


def start_desktop_session(study: ClientStudy, open_quest: Callable[..., Quest]) -> Quest:
    """Open the page in desktop mode, wait for the consent pause, confirm it from the console."""
    quest = open_quest(study.page_url(mode="desktop"), xr=False)
    quest.wait_phase("paused")
    assert quest.hooks("mode") == "desktop"
    assert quest.hooks("inXR") is False
    quest.shot("consent-wait-desktop")
    study.confirm_consent()
    return quest


def test_short_session_by_mouse_in_desktop_mode(
    short_study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    quest = start_desktop_session(short_study, open_quest)
    played = play_until(quest, lambda q, p: False)
    assert quest.phase == "done", played.phases_seen
    for phase in ("demographics", "trial_ready", "ranking", "questionnaire", "freeform"):
        assert phase in played.phases_seen, played.phases_seen
    assert any(label.startswith("T") for label, _ in played.rankings), played.rankings
    assert any(label.startswith("B") for label, _ in played.rankings), played.rankings
    assert played.questionnaires, "no questionnaire was answered"
    short_study.stop()
    check_recorded(short_study.data_dir / "clienttest" / "P001", played, mode="desktop")
    assert quest.hooks("xrFrames") == 0
