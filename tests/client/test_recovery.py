"""The client recovers by itself from a socket dropped mid-trial and from a server restart.

One session of the shipped study cut to two scenarios per set, the robot at 2x real time
(a drive lasts 1.5 s, so the test can cut it in the middle). At the eighth step of the
first study trial the server drops the socket (as a Wi-Fi drop ends it); at the eighth
step of the second the server stops and starts again with ``resume`` (``xvr serve
--resume``). Nobody touches the page meanwhile: each trial must go on (or come again as a
new attempt) and be ranked, and the session move on to the block's questionnaire; every
ranking and answer given must then be recorded exactly once. (The rest of a session is
the desktop and shipped-session tests' business.)
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.client.conftest import serving
from tests.client.harness import ClientStudy, Played, Quest, check_recorded, drive_into, play_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(900)]


@pytest.fixture
def study(tmp_path: Path) -> Iterator[ClientStudy]:
    with serving(tmp_path, 2, clock_speed=2.0) as study:
        yield study


def phases_logged(quest: Quest) -> list[str]:
    return [line.split(" phase ", 1)[1] for line in quest.hooks("log") if " phase " in line]


def test_a_dropped_socket_and_a_server_restart_mid_trial(
    study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    quest = open_quest(study.page_url())
    quest.wait_phase("paused")
    study.confirm_consent()
    played = Played()

    drive_into(quest, played, "B1-T01", 8)
    study.drop_link()
    quest.wait_until("x.log.some(line => line.endsWith(' phase reconnecting'))")
    phases = phases_logged(quest)
    assert phases[phases.index("reconnecting") - 1] == "driving", phases

    drive_into(quest, played, "B1-T02", 8)
    study.stop()
    quest.wait_phase("reconnecting")
    quest.shot("reconnecting-xr")
    study.start(resume=True)

    play_until(quest, lambda q, p: q.phase == "questionnaire", played)
    assert quest.phase == "questionnaire", quest.diagnosis()
    ranked = {label for label, _ in played.rankings}
    assert {"B1-T01", "B1-T02"} <= ranked, played.rankings
    study.stop()
    check_recorded(study.data_dir / "clienttest" / "P001", played, ended=False)
