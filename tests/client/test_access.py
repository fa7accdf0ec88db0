"""The 2-D pages and the desktop mode for a participant who uses a screen reader or a keyboard.

Checked with Playwright's accessibility snapshot (``aria_snapshot``: the tree a screen
reader is given, roles and accessible names), in desktop mode against the real server.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from tests.client.harness import ClientStudy, Quest

pytestmark = [pytest.mark.network, pytest.mark.slow]


def _desktop(study: ClientStudy, open_quest: Callable[..., Quest]) -> Quest:
    quest = open_quest(study.page_url(mode="desktop"), xr=False, shots=False)
    quest.wait_phase("paused")
    study.confirm_consent()
    return quest


def test_every_form_group_and_control_is_named_and_the_status_is_a_live_region(
    short_study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    quest = _desktop(short_study, open_quest)
    quest.wait_phase("demographics")
    form = quest.page.locator("#demographics-form")
    form.wait_for()
    tree = form.aria_snapshot()
    assert 'form "About you"' in tree, tree
    assert '- spinbutton "Age (years)"' in tree, tree
    assert '- radiogroup "Gender"' in tree, tree
    assert '- radiogroup "Normal or corrected-to-normal vision"' in tree, tree
    assert '- radio "woman"' in tree, tree
    # no control without a name: every radio and input line carries one
    for line in tree.splitlines():
        if line.strip().startswith(("- radio", "- spinbutton", "- textbox", "- radiogroup")):
            assert '"' in line, f"a control without a name: {line!r} in\n{tree}"
    status = quest.page.locator("#status")
    assert status.get_attribute("role") == "status"
    assert status.get_attribute("aria-live") == "polite"


def _focused(quest: Quest) -> str:
    return str(quest.page.evaluate("() => document.activeElement?.textContent ?? ''"))


def _tab_to(quest: Quest, name: str, *, limit: int = 40) -> None:
    """Press Tab until the focused control's name starts with ``name``."""
    for _ in range(limit):
        if _focused(quest).startswith(name):
            return
        quest.page.keyboard.press("Tab")
    raise AssertionError(
        f"Tab never reached {name!r} (at {_focused(quest)!r})\n{quest.diagnosis()}"
    )


def test_desktop_mode_by_keyboard_alone(
    short_study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    quest = _desktop(short_study, open_quest)
    quest.wait_phase("demographics")
    keyboard = quest.page.keyboard
    form = quest.page.locator("#demographics-form")
    form.wait_for()
    # the form: Tab from field to field; a number is typed, a group's first choice taken
    for _ in range(20):
        keyboard.press("Tab")
        focused = quest.page.evaluate(
            "() => ({id: document.activeElement?.id, type: document.activeElement?.type})"
        )
        if focused["id"] == "demographics-submit":
            break
        if focused["type"] == "number":
            keyboard.type("27")
        elif focused["type"] == "radio":
            keyboard.press("Space")
    assert focused["id"] == "demographics-submit", focused
    keyboard.press("Enter")
    problem = "document.getElementById('form-problem')?.textContent"
    quest.wait_until(f"x.phase !== 'demographics' || {problem}")
    assert not quest.page.evaluate(f"() => {problem}"), form.aria_snapshot()
    quest.wait_phase("instructions")
    # the scene's panels: a toolbar of real buttons, reached with Tab
    _tab_to(quest, "Continue")
    tree = quest.page.locator("#controls").aria_snapshot()
    assert 'toolbar "Study controls"' in tree and 'button "Continue' in tree, tree
    assert quest.page.locator("#announce").text_content(), "the live region says nothing"
    keyboard.press("Enter")
    quest.wait_phase("trial_ready")
    _tab_to(quest, "Start")
    keyboard.press("Enter")
    quest.wait_phase("ranking")
    announced = quest.page.locator("#announce").text_content() or ""
    assert "ranked 1 of 5" in announced, announced
    objects = quest.hooks("trial")["object_ids"]
    for rank in range(1, len(objects) + 1):
        _tab_to(quest, quest.page.evaluate(
            "() => document.querySelector('#controls button')?.textContent ?? ''"
        ))  # fmt: skip
        name = _focused(quest)
        assert f"rank it {rank}" in name, name
        assert quest.hooks("highlighted") == name.split(":")[0].split()[-1], (
            "focus shows the object"
        )
        keyboard.press("1")  # a number key ranks the focused object next
        quest.wait_until("x.rankingSoFar.length === arg", rank)
    ranked = quest.hooks("rankingSoFar")
    assert sorted(ranked) == sorted(objects)
    _tab_to(quest, "Confirm")
    keyboard.press("Enter")
    quest.wait_phase("trial_ready", "questionnaire", "instructions")
    assert quest.page_errors == []
