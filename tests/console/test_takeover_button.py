"""The console's Allow button for a takeover request (headset protocol 1.3.0), in Chromium."""

from __future__ import annotations

from typing import Any

import pytest

from tests.console.conftest import ConsoleServer

pytestmark = [pytest.mark.network, pytest.mark.slow]


def takeover(event: str) -> dict[str, Any]:
    return {
        "kind": "takeover",
        "event": event,
        "device_id": "quest-b",
        "connected_device_id": "quest-a",
    }


def test_a_refused_headset_is_shown_and_allowed_with_one_click(
    console_server: ConsoleServer, page: Any
) -> None:
    page.goto(console_server.page_url())
    page.wait_for_selector("#console-link.status-ok")
    assert page.locator("#takeover-allow").count() == 0  # nothing asks yet

    async def request() -> None:
        console_server.hub.publish(takeover("takeover_refused"))

    console_server.server.call(request())
    page.wait_for_selector("#takeover-allow", state="visible")
    text = page.inner_text("#takeover-request")
    assert "quest-b" in text and "quest-a" in text
    page.click("#takeover-allow")
    page.wait_for_selector("#control-feedback.ok")
    assert console_server.hub.controls == [("allow_takeover", None, None)]

    async def allowed() -> None:
        console_server.hub.publish(takeover("takeover_allowed"))

    console_server.server.call(allowed())
    page.wait_for_selector("#takeover-request", state="hidden")
