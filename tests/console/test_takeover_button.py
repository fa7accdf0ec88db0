"""The console's takeover card (headset protocol 1.3.0), in Chromium: a card naming each device
that asks, its knocks folded into one log line with a count, Allow for the device picked."""

from __future__ import annotations

import json
from typing import Any

import pytest

from tests.console.conftest import ConsoleServer

pytestmark = [pytest.mark.network, pytest.mark.slow]


def takeover(event: str, device: str = "quest-b") -> dict[str, Any]:
    return {
        "kind": "takeover",
        "event": event,
        "device_id": device,
        "connected_device_id": "quest-a",
    }


def test_a_knocking_headset_is_one_card_one_log_line_and_allowed_by_name(
    console_server: ConsoleServer, page: Any
) -> None:
    sent: list[dict[str, Any]] = []
    page.on("websocket", lambda ws: ws.on("framesent", lambda text: sent.append(json.loads(text))))
    page.goto(console_server.page_url())
    page.wait_for_selector("#console-link.status-ok")
    assert page.locator("#takeover-card").is_hidden()  # nothing asks yet

    async def knock(times: int, device: str) -> None:
        for _ in range(times):
            console_server.hub.publish(takeover("takeover_refused", device))

    console_server.server.call(knock(7, "quest-b"))
    console_server.server.call(knock(1, "quest-c"))
    page.wait_for_selector('#takeover-list li[data-device="quest-c"]')
    card = page.inner_text('#takeover-list li[data-device="quest-b"]')
    assert "Headset quest-b" in card and "quest-a" in card and "7 times" in card
    lines = page.locator('#event-log li[data-kind="takeover"]')
    assert lines.count() == 2  # one line per device, however often it knocked
    assert "7 times" in page.inner_text('#event-log li[data-kind="takeover"][data-knocks="7"]')

    allow = page.locator('#takeover-list button[data-device="quest-b"]')
    allow.click()  # the first click arms it: the session is handed over only on the second
    page.wait_for_selector('#takeover-list button[data-device="quest-b"].armed')
    assert console_server.hub.controls == []
    page.locator('#takeover-list button[data-device="quest-b"]').click()
    page.wait_for_selector("#control-feedback.ok")
    assert console_server.hub.controls == [("allow_takeover", None, None)]
    allowing = [f for f in sent if f.get("action") == "allow_takeover"]
    assert [f["device_id"] for f in allowing] == ["quest-b"]

    async def allowed() -> None:
        console_server.hub.publish(takeover("takeover_allowed", "quest-b"))

    console_server.server.call(allowed())
    page.wait_for_selector("#takeover-card", state="hidden")  # the server drops every request
