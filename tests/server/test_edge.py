"""The server's network edge over real sockets: Host names, tokens, idle sockets, quiet logs."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import resource
import subprocess
import sys
import time
from collections.abc import Awaitable
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from study.client import add_client_routes
from study.console import add_console_routes
from study.sansio.handshake import ServerConfig
from study.sansio.session import Session
from study.server import edge
from study.server.app import StudyServer
from study.server.hub import SessionHub
from study.server.runtime import SessionRuntime
from tests.server.helpers import TOKEN, context, hello

pytestmark = pytest.mark.network
REPOSITORY = Path(__file__).resolve().parents[2]
CLOSED_WITHIN_S = 30.0
"""How long a test waits for the server to close a socket: far beyond the 5 s rule, on a busy
machine, and far below aiohttp's own idle limit (an hour)."""


def run(coroutine: Awaitable[Any]) -> Any:
    return asyncio.run(asyncio.wait_for(coroutine, timeout=120))


async def serve(**config: Any) -> StudyServer:
    hub = SessionHub("edge")
    runtime = SessionRuntime(Session(context(trials_per_block=1)), recorder=None, hub=hub)
    hub.add_session(runtime)
    config = ServerConfig(token=TOKEN, port=0, **config)
    server = StudyServer(
        [runtime], hub, config, console=add_console_routes, client=add_client_routes
    )
    await server.start()
    return server


def origin(server: StudyServer) -> str:
    return server.origin_for("127.0.0.1")


async def closed_by_server(reader: asyncio.StreamReader) -> bytes:
    """Everything the server sent before it closed the socket (waits for the close)."""
    return await asyncio.wait_for(reader.read(), CLOSED_WITHIN_S)


# -- Host names (DNS rebinding) ------------------------------------------------------------------


def test_a_rebinding_host_is_refused_on_every_route() -> None:
    async def scenario() -> None:
        server = await serve()
        evil = f"evil.example:{server.port}"
        headers = {"Host": evil, "Origin": f"http://{evil}"}
        async with aiohttp.ClientSession() as client:
            for path in ("/", "/client/", "/console/console.js", "/nowhere"):
                async with client.get(origin(server) + path, headers=headers) as response:
                    assert response.status == 403, path
                    assert "does not answer to the name 'evil.example'" in await response.text()
            for path in (f"/ws/console?token={server.console_token}", "/ws/headset"):
                with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                    await client.ws_connect(origin(server) + path, headers=headers)
                assert refused.value.status == 403, path
            assert server.runtimes[0].connection is None
        await server.stop()

    run(scenario())


def test_the_names_of_this_server_are_answered() -> None:
    async def scenario() -> None:
        server = await serve()
        async with aiohttp.ClientSession() as client:
            for host in ("127.0.0.1", "localhost", "LOCALHOST.", "127.0.0.1"):
                headers = {"Host": f"{host}:{server.port}"}
                async with client.get(origin(server) + "/client/", headers=headers) as response:
                    assert response.status == 200, host
        await server.stop()

    run(scenario())


def test_a_dns_name_the_os_does_not_know_is_answered_once_allowed() -> None:
    """``xvr serve --allow-host lab-pc.example.org``: the lab's DNS knows the name, this
    computer does not (so ``local_names`` cannot list it); other names stay refused."""

    async def scenario() -> None:
        server = await serve(allowed_hosts=("lab-pc.example.org",))
        async with aiohttp.ClientSession() as client:
            for host, status in (
                ("lab-pc.example.org", 200),
                ("LAB-PC.example.org.", 200),
                ("evil.example", 403),
                ("example.org", 403),
            ):
                headers = {"Host": f"{host}:{server.port}"}
                async with client.get(origin(server) + "/client/", headers=headers) as response:
                    assert response.status == status, host
            allowed = {"Host": f"lab-pc.example.org:{server.port}"}
            async with client.ws_connect(server.url, headers=allowed) as ws:
                await ws.send_str(hello())
                assert json.loads((await ws.receive(timeout=30)).data)["type"] == "welcome"
        await server.stop()

    run(scenario())


def test_on_loopback_the_console_needs_its_token_and_the_pairing_token_stays_hidden() -> None:
    async def scenario() -> None:
        server = await serve()
        socket = origin(server) + "/ws/console"
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(socket) as anonymous:
                message = await anonymous.receive(timeout=10)
                assert (message.type, message.data) == (aiohttp.WSMsgType.CLOSE, 4401)
            async with client.ws_connect(f"{socket}?token={server.token}") as headset_token:
                message = await headset_token.receive(timeout=10)
                assert message.type is aiohttp.WSMsgType.CLOSE  # the pairing token is not it
            async with client.ws_connect(f"{socket}?token={server.console_token}") as console:
                snapshot = json.loads((await console.receive(timeout=10)).data)
                assert snapshot["kind"] == "snapshot"
                assert snapshot["server"]["pairing_token"] == TOKEN
        await server.stop()

    run(scenario())


# -- idle and slow sockets -----------------------------------------------------------------------


def test_an_idle_socket_and_a_trickled_request_head_are_closed() -> None:
    async def trickle(port: int) -> tuple[int, bytes]:
        """One byte every 2 s; how many were sent when the server closed, and its answer."""
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        head = f"GET /client/ HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode()
        closed = asyncio.ensure_future(closed_by_server(reader))
        sent = 0
        for sent in range(1, len(head) + 1):
            try:
                writer.write(head[sent - 1 : sent])
                await writer.drain()
            except ConnectionError:
                break
            done, _ = await asyncio.wait({closed}, timeout=2.0)  # the attacker's pace
            if done:
                break
        answer = await closed
        writer.close()
        return sent, answer

    async def scenario() -> None:
        server = await serve()
        assert server.port is not None
        reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
        started = time.monotonic()
        idle, (sent, answer) = await asyncio.gather(closed_by_server(reader), trickle(server.port))
        writer.close()
        assert idle == b"" and time.monotonic() - started < CLOSED_WITHIN_S
        assert answer == b"" and sent < 20, "the trickled head was read to its end"
        await server.stop()

    run(scenario())


def test_a_tls_handshake_that_never_comes_is_closed(tmp_path: Path) -> None:
    from study.server.certificate import ensure_certificate

    certificate = ensure_certificate(tmp_path / "certs", ("127.0.0.1", "localhost"))

    async def scenario() -> None:
        server = await serve(ssl_context=certificate.ssl_context())
        reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
        assert await closed_by_server(reader) == b""
        writer.close()
        await server.stop()

    run(scenario())


def test_a_newcomer_closes_the_oldest_idle_connections_of_its_address() -> None:
    async def scenario() -> None:
        server = await serve()
        guard = server.app[edge.GUARD_KEY]
        opened = [
            await asyncio.open_connection("127.0.0.1", server.port)
            for _ in range(edge.UNSETTLED_PER_PEER + 8)
        ]
        oldest = await asyncio.gather(*(closed_by_server(r) for r, _ in opened[:8]))
        assert oldest == [b""] * 8
        assert guard.unsettled.of_peer("127.0.0.1") == edge.UNSETTLED_PER_PEER
        async with aiohttp.ClientSession() as client, client.ws_connect(server.url) as ws:
            await ws.send_str(hello())
            assert json.loads((await ws.receive(timeout=10)).data)["type"] == "welcome"
            # the paired headset no longer counts; the newest idle socket was closed for it
            assert guard.unsettled.of_peer("127.0.0.1") == edge.UNSETTLED_PER_PEER - 1
        for _, writer in opened:
            writer.close()
        await server.stop()

    run(scenario())


def test_1100_idle_sockets_under_a_1024_file_limit_lock_no_headset_or_console_out() -> None:
    process = subprocess.Popen(
        [sys.executable, str(REPOSITORY / "tests/server/limited_server.py"), "1024"],
        cwd=REPOSITORY,
        env={**os.environ, "PYTHONPATH": str(REPOSITORY)},
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None and process.stdin is not None
    try:
        started = json.loads(process.stdout.readline())
        port, console_token = started["port"], started["console_token"]

        async def connect_both() -> None:
            async with aiohttp.ClientSession() as client:
                headset = await client.ws_connect(f"ws://127.0.0.1:{port}/ws/headset")
                await headset.send_str(hello())
                assert json.loads((await headset.receive()).data)["type"] == "welcome"
                console = await client.ws_connect(
                    f"ws://127.0.0.1:{port}/ws/console?token={console_token}"
                )
                assert json.loads((await console.receive()).data)["kind"] == "snapshot"
                await headset.close()
                await console.close()

        async def scenario() -> float:
            idle = await asyncio.wait_for(
                asyncio.gather(*(asyncio.open_connection("127.0.0.1", port) for _ in range(1100))),
                60,
            )
            began = time.monotonic()
            await asyncio.wait_for(connect_both(), 5.0)  # the lab's figure: within 5 s
            took = time.monotonic() - began
            for _, writer in idle:
                writer.close()
            return took

        took = run(scenario())
    finally:
        _, log = process.communicate(timeout=60)  # closes its standard input: it stops
    assert took < 5.0
    assert "Traceback" not in log and "Too many open files" not in log, log[-2000:]
    assert log.count("to keep room for new ones") <= 2, log[-2000:]  # once a minute at most


# -- one line, not a traceback -------------------------------------------------------------------


@pytest.mark.parametrize(
    "request_head",
    [
        b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nno colon here\r\n\r\n",
        b"GET / HTTP/9.9\r\nHost: 127.0.0.1\r\n\r\n",
        b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + bytes(40),  # TLS to the plain port
    ],
    ids=["bad header", "bad version", "tls to plain http"],
)
def test_a_malformed_request_is_one_log_line(
    request_head: bytes, caplog: pytest.LogCaptureFixture
) -> None:
    async def scenario() -> bytes:
        server = await serve()
        reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
        writer.write(request_head)
        answer = await closed_by_server(reader)
        writer.close()
        await server.stop()
        return answer

    with caplog.at_level(logging.DEBUG, logger="aiohttp"):
        answer = run(scenario())
    assert answer.startswith(b"HTTP/1.") and b" 400 " in answer.split(b"\r\n")[0]
    lines = [r for r in caplog.records if r.name.startswith("aiohttp")]
    assert len(lines) == 1, [r.getMessage() for r in lines]
    assert lines[0].exc_info is None and "malformed HTTP request from" in lines[0].getMessage()


def test_accept_failures_are_logged_once_a_minute(caplog: pytest.LogCaptureFixture) -> None:
    async def scenario() -> None:
        loop = asyncio.get_running_loop()
        undo = edge.quiet_accept_failures(loop)
        error = OSError(24, "Too many open files")
        for _ in range(500):  # as asyncio reports each failed accept()
            loop.call_exception_handler({"message": edge.ACCEPT_FAILURE, "exception": error})
        undo()

    with caplog.at_level(logging.INFO):
        run(scenario())
    lines = [r for r in caplog.records if "open files" in r.getMessage()]
    assert len(lines) == 1 and lines[0].exc_info is None
    assert "ulimit -n" in lines[0].getMessage()


def test_the_soft_file_limit_is_raised_as_far_as_the_hard_one_allows() -> None:
    limits = {resource.RLIMIT_NOFILE: (1024, 4096)}

    def set_limit(which: int, value: tuple[int, int]) -> None:
        limits[which] = value

    raised = edge.raise_file_limit(get=limits.__getitem__, set_=set_limit)
    assert (raised.before, raised.after) == (1024, 4096)
    assert limits[resource.RLIMIT_NOFILE] == (4096, 4096)
    kept = edge.raise_file_limit(get=limits.__getitem__, set_=set_limit)
    assert kept.before == kept.after == 4096


def test_the_log_budget_says_how_many_lines_it_held_back() -> None:
    now = [0.0]
    budget = edge.LogBudget(2, clock=lambda: now[0])
    assert [budget.take() for _ in range(5)] == [0, 0, None, None, None]
    now[0] = 59.9
    assert budget.take() is None
    now[0] = 60.0
    assert budget.take() == 4
