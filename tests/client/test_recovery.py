"""The client recovers by itself from a socket dropped mid-trial and from a server restart.

A short study (training and one trial per block) with the robot at 2x real time, so a
drive lasts 1.5 s and the test can cut it in the middle: it waits for the eighth step of
the first study trial, then drops the socket from the server side (as a Wi-Fi drop ends
it) or stops the server and starts it again with ``resume`` (``xvr serve --resume``).
Nobody touches the page meanwhile: the trial must go on (or come again as a new attempt),
be ranked, and the session move on to the block's questionnaire; every ranking and
answer given must then be recorded exactly once. (The rest of the session is the
desktop and shipped-session tests' business.)
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.client.conftest import make_study
from tests.client.harness import ClientStudy, Played, Quest, check_recorded, play_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(900)]


@pytest.fixture
def study(tmp_path: Path) -> Iterator[ClientStudy]:
    study = make_study(tmp_path, trials_per_block=1, clock_speed=2.0)
    study.start()
    try:
        yield study
    finally:
        study.stop()
        study.loop_thread.close()


def drive_into_first_study_trial(study: ClientStudy, quest: Quest) -> Played:
    """Play training, start the first study trial and wait until its eighth step."""
    quest.wait_phase("paused")
    study.confirm_consent()
    played = play_until(
        quest, lambda q, p: q.phase == "trial_ready" and q.hooks("trial.trial_id").startswith("B")
    )
    steps_before = quest.hooks("stats().stepRoundTripMs.n")
    quest.press_a()
    quest.wait_until("x.stats().stepRoundTripMs.n >= arg", steps_before + 8)
    return played


def play_past_the_interrupted_trial(quest: Quest, played: Played) -> None:
    """Play on until the block's questionnaire: the interrupted trial was ranked and recorded."""
    play_until(quest, lambda q, p: q.phase == "questionnaire", played)
    assert quest.phase == "questionnaire", quest.diagnosis()
    assert any(label.startswith("B1-") for label, _ in played.rankings), played.rankings


def phases_logged(quest: Quest) -> list[str]:
    return [line.split(" phase ", 1)[1] for line in quest.hooks("log") if " phase " in line]


def test_a_socket_dropped_mid_trial(study: ClientStudy, open_quest: Callable[..., Quest]) -> None:
    quest = open_quest(study.page_url())
    played = drive_into_first_study_trial(study, quest)
    study.drop_link()
    quest.wait_until("x.log.some(line => line.endsWith(' phase reconnecting'))")
    phases = phases_logged(quest)
    assert phases[phases.index("reconnecting") - 1] == "driving", phases
    play_past_the_interrupted_trial(quest, played)
    study.stop()
    check_recorded(study.data_dir / "clienttest" / "P001", played, ended=False)


def test_a_server_restart_with_resume(study: ClientStudy, open_quest: Callable[..., Quest]) -> None:
    quest = open_quest(study.page_url())
    played = drive_into_first_study_trial(study, quest)
    study.stop()
    quest.wait_phase("reconnecting")
    quest.shot("reconnecting-xr")
    study.start(resume=True)
    play_past_the_interrupted_trial(quest, played)
    study.stop()
    check_recorded(study.data_dir / "clienttest" / "P001", played, ended=False)
