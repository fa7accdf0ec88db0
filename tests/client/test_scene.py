"""The scene in the emulated Quest 3: pointing feedback, the trial bar's place, the final look.

A short session of the shipped scenarios with the robot at real speed (clock 1), so the
drive and the hold can be photographed (``tests/artifacts/client/look-*.png``, the
screenshots of docs/participant-client.md).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.client.conftest import serving
from tests.client.harness import ClientStudy, Quest, play_until

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(900)]

# Every press the app asks a controller to pulse, recorded by wrapping iwer's actuator.
WATCH_PULSES = """() => {
  window.__pulses = [];
  for (const hand of ['left', 'right']) {
    const actuator = window.__iwer.controllers[hand].inputSource.gamepad.hapticActuators[0];
    actuator.pulse = (value, ms) => {
      window.__pulses.push([hand, value, ms]);
      return Promise.resolve(true);
    };
  }
}"""


@pytest.fixture
def real_speed_study(tmp_path: Path) -> Iterator[ClientStudy]:
    with serving(tmp_path, 1, clock_speed=1.0) as study:
        yield study


def test_pointing_feedback_the_bar_and_the_look_in_vr(
    real_speed_study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    quest = open_quest(real_speed_study.page_url())
    quest.wait_phase("paused")
    real_speed_study.confirm_consent()
    play_until(quest, lambda q, p: q.phase == "trial_ready" and bool(q.hooks("inXR")))
    quest.wait_until("x.barPlacement !== null")
    placement = quest.hooks("barPlacement")
    assert placement["clear"], placement
    assert 1.2 < placement["eyeHeight"] < 2.2, placement
    quest.page.evaluate(WATCH_PULSES)

    # the Start button under the ray: hovered, the ray ends on it, a pulse on the press
    start = quest.target("button", "start")
    quest.aim(start["world"])
    quest.wait_frames(2)
    right = next(p for p in quest.hooks("pointing") if p["hand"] == "right")
    assert right["target"] == {"kind": "button", "id": "start"}, right
    assert abs(right["length"] - 0.3) < 0.05, right  # aimed from 0.3 m before it
    quest.shot("look-trial-ready-xr")
    quest.press("trigger")
    quest.wait_phase("driving")
    assert quest.page.evaluate("() => window.__pulses.length") == 1

    # the drive and the hold, photographed (training: rays and outlines both shown)
    quest.wait_frames(20)
    quest.shot("look-driving-xr")
    # The hold lasts one real second: on a busy machine the drive's screenshot can outlast
    # it (the page is then ranking), so the hold is photographed only while it is on.
    if quest.wait_phase("hold", "ranking") == "hold":
        quest.shot("look-hold-xr")
    quest.wait_phase("ranking")

    # an object under the ray is boxed; a trigger pull ranks it and pulses
    first = quest.hooks("trial")["object_ids"][0]
    quest.aim(quest.target("object", first)["world"])
    quest.wait_frames(2)
    right = next(p for p in quest.hooks("pointing") if p["hand"] == "right")
    assert right["target"] == {"kind": "object", "id": first}, right
    assert quest.hooks("highlighted") == first
    quest.press("trigger")
    quest.wait_until("x.rankingSoFar.length === 1")
    assert quest.page.evaluate("() => window.__pulses.length") == 2

    # pointing at the sky: nothing targeted, the ray runs to the room's end (not 4 m)
    head = quest.page.evaluate(
        "() => { const p = window.__iwer.position; return [p.x, p.y, p.z]; }"
    )
    # aim() puts the controller 0.3 m before the aimed point: aim near the head, up and ahead,
    # so the controller stays by the participant (aiming 28 m away put it 20 m up and 20 m
    # ahead, and the ray's length then depended on where the scenario puts the observer)
    for hand in ("left", "right"):
        quest.aim({"x": head[0] + 0.05, "y": head[1] + 1.0, "z": head[2] - 1.0}, hand)
    quest.wait_frames(2)
    right = next(p for p in quest.hooks("pointing") if p["hand"] == "right")
    assert right["target"] is None and right["length"] > 20, right  # the room's radius is 30 m
    assert quest.hooks("highlighted") is None
    # a trigger pull at nothing registers nothing, and does not pulse
    quest.press("trigger")
    quest.wait_frames(2)
    assert quest.page.evaluate("() => window.__pulses.length") == 2
    for obj in quest.hooks("trial")["object_ids"][1:3]:
        quest.point_and_pull("object", obj)
    quest.wait_until("x.rankingSoFar.length === 3")
    for hand in ("left", "right"):  # the rays out of the view
        quest.aim({"x": head[0], "y": head[1] - 1.0, "z": head[2] - 1.0}, hand)
    quest.wait_frames(2)
    quest.shot("look-ranking-xr")
    stats = quest.hooks("stats()")
    print(f"frame work {stats['frameWorkMs']}, pointing {stats['pointingMs']}")
    assert stats["pointingMs"]["n"] > 0
    assert quest.page_errors == []
