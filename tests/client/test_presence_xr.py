"""Out of VR mid-drive, the robot does not drive on: a headset asleep, then a reload.

The shipped study cut to two scenarios per set, in the emulated Quest 3, the robot at 2x
real time. In the first training trial the headset goes to sleep after the fifth step (the
emulator's XR session turns hidden, as when the headset is taken off); in the second the
page is reloaded after the fifth step (it comes back on the 2-D page, out of VR). Each time
the page reports the participant away, the server holds the trial and records the cut
attempt as repeated with what was seen of it; back in VR the trial comes again as attempt 2,
"Welcome back", from the start pose, and is ranked as any trial.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from study.recording.reader import read_table
from tests.client.conftest import serving
from tests.client.harness import ClientStudy, Played, Quest, check_recorded, drive_into, play_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(900)]

STEPS_SEEN = 5


@pytest.fixture
def study(tmp_path: Path) -> Iterator[ClientStudy]:
    with serving(tmp_path, 2, clock_speed=2.0) as study:
        yield study


def held_away(quest: Quest, study: ClientStudy) -> None:
    quest.wait_until("x.phase === 'paused' && x.view.pause.reason_code === 'away'")
    assert study.snapshot()["phase"] == "paused"


def welcomed_back(quest: Quest, trial_id: str) -> None:
    quest.wait_until(
        "x.phase === 'trial_ready' && x.trial.trial_id === arg && x.trial.attempt === 2", trial_id
    )
    assert quest.hooks("view.welcomeBack") is True
    assert quest.hooks("presence") == {"in_vr": True, "visible": True, "present": True}


def test_asleep_or_reloaded_mid_drive_the_trial_waits_and_comes_again(
    study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    quest = open_quest(study.page_url())
    quest.wait_phase("paused")
    study.confirm_consent()
    played = Played()

    # the headset asleep (or taken off): its XR session hidden
    drive_into(quest, played, "T1", STEPS_SEEN)
    quest.page.evaluate("() => window.__iwer.updateVisibilityState('hidden')")
    held_away(quest, study)
    assert quest.hooks("presence") == {"in_vr": True, "visible": False, "present": False}
    quest.page.evaluate("() => window.__iwer.updateVisibilityState('visible')")
    welcomed_back(quest, "T1")

    # a reload: the page comes back out of VR, and Enter VR brings the trial again
    drive_into(quest, played, "T2", STEPS_SEEN)
    quest.page.reload()
    held_away(quest, study)
    assert quest.hooks("presence") == {"in_vr": False, "visible": True, "present": False}
    assert "press Enter VR: the drive starts again" in quest.page.inner_text("#status")
    quest.shot("away-after-reload")
    quest.enter_vr()
    welcomed_back(quest, "T2")
    quest.shot("welcome-back-xr")

    play_until(quest, lambda q, p: q.phase == "questionnaire", played)
    drive_steps = study.runtime.session.ctx.drive_steps
    study.stop()
    folder = study.data_dir / "clienttest" / "P001"
    check_recorded(folder, played, ended=False)
    training = [t for t in read_table(folder, "trials").to_pylist() if t["phase"] == "training"]
    seen = {
        (t["trial_index"], t["attempt"]): (
            t["status"],
            t["seen_drive_fraction"],
            t["seen_hold_fraction"],
        )
        for t in training
    }
    for index in (1, 2):
        status, drive, hold = seen[(index, 1)]
        assert status == "repeated" and hold == 0.0
        assert STEPS_SEEN / drive_steps <= drive < 1.0, seen
        assert seen[(index, 2)] == ("completed", 1.0, 1.0)
