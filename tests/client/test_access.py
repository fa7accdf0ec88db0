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
