"""The virtual headset's core plays the shared headset scripts as the participant page does.

``tests/fixtures/headset_scripts.json`` is read by this test and by the page's node test
(``tests/client/js/core.test.mjs``): the same server messages must get the same replies
from both cores. The virtual headset's participant answers by itself, after a delay: its
delayed sends are due at the script's next participant step (answers) or its next wait
step (a state, paced by the policy step, or a send that waits only for the hold).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from study.protocol import load_protocol
from study.sim.headset import HeadsetCore, Send
from study.sim.participant import SimulatedParticipant, load_model

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "headset_scripts.json"
PARTICIPANT_EVENTS = frozenset(
    {"demographics", "instructions_done", "a_press", "ranking", "questionnaire", "freeform"}
)


def load_scripts() -> list[dict[str, Any]]:
    doc = json.loads(FIXTURE.read_text())

    def resolve(message: dict[str, Any] | None) -> dict[str, Any] | None:
        if message is None or "$like" not in message:
            return message
        changes = {k: v for k, v in message.items() if k != "$like"}
        return {**copy.deepcopy(doc["messages"][message["$like"]]), **changes}

    return [
        {
            **script,
            "steps": [{**step, "server": resolve(step.get("server"))} for step in script["steps"]],
        }
        for script in doc["scripts"]
    ]


def due_at_clock(send: Send) -> bool:
    """A send paced by the protocol's clock, not by the participant."""
    return send.message["type"] not in PARTICIPANT_EVENTS or send.delay_s == 0


def matches(frame: dict[str, Any], expected: dict[str, Any]) -> bool:
    return all(frame.get(key) == value for key, value in expected.items())


@pytest.mark.parametrize("script", load_scripts(), ids=lambda s: s["name"])
def test_the_virtual_headset_plays_the_shared_script(script: dict[str, Any]) -> None:
    person = SimulatedParticipant.create(load_model(), seed=1, number=7)
    core = HeadsetCore(person, protocol=load_protocol())
    held: list[Send] = []
    for index, step in enumerate(script["steps"], start=1):
        now: list[Send] = []
        if "presence" in step:
            now.extend(core.set_presence(**step["presence"]))
        if step.get("server") is not None:
            for send in core.handle(step["server"]):
                (now if send.immediate else held).append(send)
        if "participant" in step or "wait_s" in step:
            clock = "wait_s" in step
            due = [s for s in held if due_at_clock(s) == clock]
            held = [s for s in held if s not in due]
            now.extend(due)
        frames = [core.emit(s.message) if s.event else s.message for s in now]
        sent = [(f["type"], f.get("seq"), f.get("step")) for f in frames]
        where = f"{script['name']}, step {index}: sent {sent}"
        assert len(frames) == len(step["sends"]), where
        for frame, expected in zip(frames, step["sends"], strict=True):
            assert matches(frame, expected), f"{where}, expected {expected}"
