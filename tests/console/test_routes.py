"""The console's aiohttp routes over real loopback sockets (aiohttp's test server on port 0)."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
from aiohttp import WSMsgType, web
from aiohttp.test_utils import TestClient, TestServer

from study.console import CONSOLE_SOCKET_PATH, add_console_routes
from study.console.messages import UNAUTHORIZED_CLOSE_CODE
from tests.console.fake_hub import FakeHub, ScriptedSession, log_line, session_outline

pytestmark = pytest.mark.network
TOKEN = "console-token-42"
SOCKET = f"{CONSOLE_SOCKET_PATH}?token={TOKEN}"
"""The console socket with the console token, as a script opens it."""


def run(scenario: Callable[[TestClient, FakeHub], Awaitable[None]], *, token: str = TOKEN) -> None:
    async def main() -> None:
        hub = FakeHub()
        app = web.Application()
        add_console_routes(app, hub, token=token)
        async with TestClient(TestServer(app, host="127.0.0.1", port=0)) as client:
            await scenario(client, hub)

    asyncio.run(main())


async def receive(ws: Any, timeout: float = 2.0) -> dict[str, Any]:
    message = await ws.receive(timeout)
    assert message.type == WSMsgType.TEXT, message
    return json.loads(message.data)


def test_page_and_its_files_are_served() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        page = await client.get("/")
        assert page.status == 200 and "Experimenter console" in await page.text()
        for name in ("console.js", "fold.js", "scene.js", "console.css"):
            response = await client.get(f"/console/{name}")
            assert response.status == 200, name
        icon = await client.get("/favicon.ico")
        assert icon.status == 200 and icon.headers["Content-Type"] == "image/svg+xml"
        assert (await icon.text()).startswith("<svg")

    run(scenario)


def test_console_gets_the_snapshot_then_every_event() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        hub.publish(session_outline([], []))
        # A console that connects once the broadcaster has folded the outline in (it runs
        # on its own task): connect until the snapshot holds an event, within the deadline.
        async with asyncio.timeout(30):
            while not (snapshot := await receive(ws := await client.ws_connect(SOCKET)))["events"]:
                await ws.close()
        assert snapshot["kind"] == "snapshot" and snapshot["participant"] == "P007"
        assert [e["kind"] for e in snapshot["events"]] == ["session"]
        hub.publish(
            {"kind": "ranking", "trial_id": "B1-T01", "attempt": 1, "ranking": ["o1", "o2"],
             "ground_truth": ["o1", "o2"], "importance": {"o1": 0.0, "o2": 0.0},
             "tau": float("nan")}
        )  # fmt: skip
        ranking = await receive(ws)
        assert ranking["kind"] == "ranking" and ranking["tau"] is None  # NaN is not JSON
        await ws.close()

    run(scenario)


def test_controls_reach_the_hub_and_each_gets_a_reply() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        ws = await client.ws_connect(SOCKET)
        await receive(ws)
        await ws.send_json(
            {"kind": "control", "action": "repeat", "reason": "sneezed", "request_id": 1}
        )
        frames = [await receive(ws), await receive(ws)]
        reply = next(f for f in frames if f["kind"] == "control_result")
        assert reply == {
            "kind": "control_result",
            "request_id": 1,
            "action": "repeat",
            "ok": True,
            "error": None,
        }
        assert hub.controls == [("repeat", "sneezed", None)]
        await ws.send_json({"kind": "control", "action": "skip", "request_id": 2})
        refused = await receive(ws)
        assert refused["ok"] is False and "needs a reason" in refused["error"]
        await ws.send_str("{not json")
        assert "must be JSON" in (await receive(ws))["error"]
        assert hub.controls == [("repeat", "sneezed", None)]
        await ws.close()

    run(scenario)


def test_a_control_the_session_refuses_is_answered_with_the_sessions_reason() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        ScriptedSession(hub)  # waiting for consent: there is no trial to repeat
        ws = await client.ws_connect(SOCKET)
        await receive(ws)
        await ws.send_json(
            {"kind": "control", "action": "repeat", "reason": "x", "request_id": "r"}
        )
        reply = await receive(ws)
        assert (
            reply["ok"] is False
            and "phase 'consent'" in reply["error"]
            and reply["request_id"] == "r"
        )
        assert hub.controls == []
        await ws.close()

    run(scenario)


@pytest.mark.parametrize("query", ["", "?token=", "?token=console-token-41"])
def test_without_the_token_a_console_sees_nothing_and_changes_nothing(query: str) -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        hub.publish(session_outline([], []))
        ws = await client.ws_connect(CONSOLE_SOCKET_PATH + query)
        await ws.send_json({"kind": "control", "action": "abort", "reason": "x"})
        message = await ws.receive(2.0)
        assert message.type == WSMsgType.CLOSE and message.data == UNAUTHORIZED_CLOSE_CODE
        assert hub.controls == []

    run(scenario)


def test_with_the_token_a_console_works() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        ws = await client.ws_connect(f"{CONSOLE_SOCKET_PATH}?token={TOKEN}")
        assert (await receive(ws))["kind"] == "snapshot"
        await ws.send_json({"kind": "control", "action": "pause"})
        frames = [await receive(ws), await receive(ws)]
        assert any(f["kind"] == "control_result" and f["ok"] for f in frames)
        assert hub.controls == [("pause", None, None)]
        await ws.close()

    run(scenario)


def test_the_page_with_the_token_sets_a_cookie_and_drops_the_token_from_the_address() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        response = await client.get(f"/?token={TOKEN}&participant=P002", allow_redirects=False)
        assert response.status == 303 and response.headers["Location"] == "/?participant=P002"
        cookie = response.cookies[f"xvr-console-{client.port}"]
        assert cookie.value == TOKEN and cookie["httponly"] and cookie["samesite"] == "Strict"
        ws = await client.ws_connect(CONSOLE_SOCKET_PATH)  # the cookie jar sends it
        assert (await receive(ws))["kind"] == "snapshot"
        await ws.close()
        wrong = await client.get("/?token=console-token-41", allow_redirects=False)
        assert wrong.status == 200 and not wrong.cookies  # the page, which asks for the token

    run(scenario)


def test_a_cookie_for_another_port_or_token_opens_nothing() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        for name, value in ((f"xvr-console-{client.port + 1}", TOKEN),
                            (f"xvr-console-{client.port}", "console-token-41")):  # fmt: skip
            client.session.cookie_jar.clear()
            client.session.cookie_jar.update_cookies({name: value})
            ws = await client.ws_connect(CONSOLE_SOCKET_PATH)
            message = await ws.receive(2.0)
            assert message.type == WSMsgType.CLOSE and message.data == UNAUTHORIZED_CLOSE_CODE

    run(scenario)


def test_a_console_that_typed_the_token_is_given_the_cookie() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        ws = await client.ws_connect(SOCKET)
        assert (await receive(ws))["kind"] == "snapshot"
        await ws.close()
        again = await client.ws_connect(CONSOLE_SOCKET_PATH)  # after a reload: no token
        assert (await receive(again))["kind"] == "snapshot"
        await again.close()

    run(scenario)


def test_a_page_from_another_origin_is_refused() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        response = await client.get(
            CONSOLE_SOCKET_PATH,
            headers={
                "Origin": "http://elsewhere.invalid",
                "Connection": "Upgrade",
                "Upgrade": "websocket",
                "Sec-WebSocket-Version": "13",
                "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
            },
        )
        assert response.status == 403

    run(scenario)


def test_several_consoles_follow_and_one_leaving_does_not_disturb_the_others() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        consoles = [await client.ws_connect(SOCKET) for _ in range(3)]
        for ws in consoles:
            await receive(ws)
        assert len(hub.queues) == 1  # one hub subscription, whatever the number of consoles
        hub.publish(log_line("first"))
        for ws in consoles:
            assert (await receive(ws))["message"] == "first"
        await consoles[0].close()
        hub.publish(log_line("second"))
        for ws in consoles[1:]:
            assert (await receive(ws))["message"] == "second"
        late = await client.ws_connect(SOCKET)
        history = [entry["message"] for entry in (await receive(late))["events"]]
        assert history == ["first", "second"]
        for ws in (*consoles[1:], late):
            await ws.close()

    run(scenario)


def test_a_failing_hub_costs_the_console_nothing_but_that_control() -> None:
    async def scenario(client: TestClient, hub: FakeHub) -> None:
        async def broken_control(action: str, **options: str | None) -> None:
            raise ValueError("bug in the hub")

        hub.control = broken_control  # type: ignore[method-assign]
        ws = await client.ws_connect(SOCKET)
        await receive(ws)
        await ws.send_json({"kind": "control", "action": "pause", "request_id": 9})
        reply = await receive(ws)
        assert reply["ok"] is False and "failed" in reply["error"] and reply["request_id"] == 9
        hub.publish(log_line("still here"))
        assert (await receive(ws))["message"] == "still here"
        await ws.close()

    run(scenario)


class TwoSessionHub(FakeHub):
    """A hub serving two participants whose control names the participant, like the server's."""

    def snapshot(self) -> dict[str, Any]:
        return {"study": "demo", "server": {}, "sessions": [
            {"participant": "P001", "phase": "demographics", "block_order": ["XAI"]},
            {"participant": "P002", "phase": "instructions", "block_order": ["None"]},
        ]}  # fmt: skip

    async def control(  # type: ignore[override]
        self, action: str, reason: str | None = None, note: str | None = None,
        participant: str | None = None, device_id: str | None = None,
    ) -> dict[str, Any]:  # fmt: skip
        self.controls.append((action, reason, participant))
        return {"ok": True, "code": None, "reason": None}


def test_a_console_follows_one_participant_and_steers_only_that_session() -> None:
    async def main() -> None:
        hub = TwoSessionHub()
        app = web.Application()
        add_console_routes(app, hub, token=TOKEN)
        async with TestClient(TestServer(app, host="127.0.0.1", port=0)) as client:
            ws = await client.ws_connect(f"{SOCKET}&participant=P002")
            snapshot = await receive(ws)
            assert snapshot["participant"] == "P002"
            assert snapshot["participants"] == ["P001", "P002"]
            assert snapshot["live"]["phase"] == "instructions"
            hub.publish({**log_line("for P001"), "participant": "P001"})
            hub.publish({**log_line("for P002"), "participant": "P002"})
            assert (await receive(ws))["message"] == "for P002"
            await ws.send_json({"kind": "control", "action": "pause", "request_id": 1})
            assert (await receive(ws))["ok"] is True
            assert hub.controls == [("pause", None, "P002")]
            default = await client.ws_connect(SOCKET)
            assert (await receive(default))["participant"] == "P001"  # the server's first
            await ws.close()
            await default.close()

    asyncio.run(main())
