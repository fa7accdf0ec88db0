"""A participant in the emulated Quest 3 plays a session; the recorded data holds what they did."""

from __future__ import annotations

import os
from collections.abc import Callable

import pytest

from tests.client.harness import ClientStudy, Quest, check_recorded, play_until

pytestmark = [
    pytest.mark.network,
    pytest.mark.slow,
    pytest.mark.timeout(900),
    pytest.mark.skipif(
        os.environ.get("XVR_CLIENT_E2E") != "1",
        reason="opt-in (XVR_CLIENT_E2E=1): a short session in the emulated Quest 3 took more "
        "than 8 min on the 2 shared cores under load (software-rendered XR frames at ~4 Hz, "
        "step round trips ~1 s), too long for make test's budget until it is made lighter",
    ),
]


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
