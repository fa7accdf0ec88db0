"""The console shows the participant out of VR and the trial held for them, in headless
Chromium, against the real server with a virtual headset that leaves VR mid-drive."""

from __future__ import annotations

from typing import Any

import pytest

from study.recording.reader import read_table
from study.sim.headset import Absence
from tests.console.conftest import LiveStudy, scaled

pytestmark = [pytest.mark.network, pytest.mark.slow]

RECORD_SHOWN = """() => {
  window.__shown = [];
  const nodes = ['#phase-detail', '#paused-banner', '#headset-text', '#btn-resume']
    .map((s) => document.querySelector(s));
  const note = () => {
    const banner = nodes[1].hidden ? '' : nodes[1].textContent;
    const [detail, , headset, resume] = nodes.map((node) => node.textContent);
    const text = [detail, banner, headset, resume].join(' | ');
    if (window.__shown[window.__shown.length - 1] !== text) window.__shown.push(text);
  };
  for (const node of nodes) {
    new MutationObserver(note).observe(node,
      { subtree: true, childList: true, characterData: true, attributes: true });
  }
  note();
}"""
"""Collects, in the page, the phase detail, the banner, the headset's status and the Resume
button's label the moment any of them is drawn."""


def test_the_console_shows_the_participant_away_and_the_trial_held_until_they_are_back(
    live_study: LiveStudy, page: Any
) -> None:
    page.goto(live_study.page_url)
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Before the session'"
    )
    page.click("#btn-consent")
    page.wait_for_function("document.querySelector('#phase-title').textContent === 'Demographics'")
    page.evaluate(RECORD_SHOWN)
    plan = live_study.runtime.session.ctx.plan
    first = next(t for t in plan.trials if t.block == 1)
    headset = live_study.start_headset(
        speed=40.0, absence=Absence(first.trial_id, at_step=5, away_s=1.0)
    )
    stats = headset.result(timeout=scaled(300))
    assert stats.finished == "done" and stats.errors == []
    page.wait_for_function(
        "document.querySelector('#phase-title').textContent === 'Session complete'"
    )

    shown: list[str] = page.evaluate("window.__shown")
    held = [s for s in shown if "held: participant away" in s]
    assert held, shown
    detail, banner, headset_text, resume = held[0].split(" | ")
    assert detail.endswith("· held: participant away")
    assert banner == (
        f"PARTICIPANT OUT OF VR: {first.trial_id} is held; it starts again as attempt 2 when "
        "the participant is back in VR. Resume runs it on without them (recorded as not seen)."
    )
    assert headset_text.endswith("· participant out of VR")
    assert resume == "Resume without the participant"
    after = shown[shown.index(held[-1]) + 1 :]
    assert any("waiting for the A press" in s and "out of VR" not in s for s in after), after
    log = page.inner_text("#event-log")
    assert f"participant out of VR during the drive of {first.trial_id} attempt 1" in log
    assert "participant back in VR" in log

    trials = read_table(live_study.data_dir / "consoletest" / "P001", "trials").to_pylist()
    attempts = [(t["attempt"], t["status"]) for t in trials
                if t["trial_index"] == first.trial_index and t["phase"] == "study"]  # fmt: skip
    assert attempts == [(1, "repeated"), (2, "completed")]
