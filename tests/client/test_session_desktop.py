"""A participant in desktop mode (no XR) plays a short session by mouse against the real server.

The recorded data must hold every ranking and answer the test clicked, exactly once.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import pytest

from tests.client.harness import ClientStudy, Quest, check_recorded, play_until

pytestmark = [
    pytest.mark.network,
    pytest.mark.slow,
    pytest.mark.skipif(
        os.environ.get("XVR_CLIENT_E2E") != "1",
        reason="opt-in (XVR_CLIENT_E2E=1) until it is reliably green: under load a click in "
        "the second ranking was not registered (see docs/participant-client.md, Tests)",
    ),
]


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
    check_recorded(short_study.data_dir / "clienttest" / "P001", played)
    assert quest.hooks("xrFrames") == 0
