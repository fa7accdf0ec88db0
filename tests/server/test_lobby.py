"""Before the session: choosing and starting a participant from the console (study.server.lobby)."""

from __future__ import annotations

import asyncio
import json
import os
from collections.abc import Awaitable
from dataclasses import replace
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from study.design.ledger import Ledger, LedgerEvent, Status, replay
from study.recording.reader import read_table
from study.sansio.session import Phase
from study.server.launch import plan_for, start_lobby_server
from study.server.lobby import (
    ENTERED,
    FROM_LEDGER,
    INTERRUPTED,
    LobbyError,
    admission_problem,
    candidate,
    check_study_name,
)
from tests.fixtures import reduced_protocol, synthetic_inputs
from tests.server.helpers import TOKEN, hello


def ledger_of(*events: tuple[str, int]) -> Any:
    return replay(LedgerEvent("t", action, p) for action, p in events)  # type: ignore[arg-type]


def run(coroutine: Awaitable[Any]) -> Any:
    return asyncio.run(asyncio.wait_for(coroutine, timeout=60))  # type: ignore[arg-type]


# -- the rules, pure --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("events", "recorded", "resume", "expected"),
    [
        ((), None, False, None),
        ((("assign", 3),), "in_progress", False, "--resume"),
        ((("assign", 3), ("complete", 3)), "completed", False, "already completed"),
        ((), "completed", False, "does not know"),
        ((), "in_progress", False, "does not know"),
        ((("assign", 3), ("abort", 3)), "aborted", False, None),  # moved aside, then anew
        ((), None, True, "nothing of P003 is recorded"),
        ((("assign", 3),), "in_progress", True, None),
        ((("assign", 3), ("complete", 3)), "completed", True, "nothing to resume"),
    ],
)
def test_admission_names_why_a_participant_cannot_start(
    events: tuple[tuple[str, int], ...], recorded: str | None, resume: bool, expected: str | None
) -> None:
    problem = admission_problem(ledger_of(*events), 3, recorded, resume=resume)
    if expected is None:
        assert problem is None
    else:
        assert problem is not None and expected in problem


def test_the_proposal_is_the_ledgers_next_and_an_interrupted_session_is_resumed() -> None:
    ledger = ledger_of(("assign", 1), ("complete", 1), ("assign", 2))
    recorded = {1: "completed", 2: "in_progress"}
    # After a crash the interrupted P002 comes first, not the next new participant.
    first = candidate("s", ledger, None, recorded.get)
    assert (first.number, first.source, first.resume) == (2, INTERRUPTED, True)
    assert first.problem is None
    # Once nothing is interrupted (P002 lost: no recording), the ledger's next is proposed.
    proposal = candidate("s", ledger, None, {1: "completed"}.get)
    assert (proposal.number, proposal.participant, proposal.source) == (3, "P003", FROM_LEDGER)
    assert proposal.ledger_status == Status.FREE.value and not proposal.resume
    assert proposal.problem is None
    interrupted = candidate("s", ledger, 2, recorded.get)
    assert interrupted.source == ENTERED and interrupted.resume and interrupted.problem is None
    assert candidate("s", ledger, 3, recorded.get).source == FROM_LEDGER  # typed, but the next
    done = candidate("s", ledger, 1, recorded.get)
    assert not done.resume and done.problem is not None and "completed" in done.problem


@pytest.mark.parametrize("name", ["", "  ", "../x", "a/b", "x" * 65, ".hidden", None, 7])
def test_a_study_name_must_be_a_plain_folder_name(name: object) -> None:
    with pytest.raises(LobbyError, match="folder name"):
        check_study_name(name)


def test_a_study_name_is_stripped() -> None:
    assert check_study_name(" immersive-xai ") == "immersive-xai"


# -- the server started without a session -------------------------------------------------------


async def first_reply(url: str, frame: str) -> dict[str, Any]:
    async with aiohttp.ClientSession() as client, client.ws_connect(url) as ws:
        await ws.send_str(frame)
        return dict(json.loads((await ws.receive(timeout=10)).data))


@pytest.fixture
def inputs(tmp_path: Path) -> Any:
    return synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=1), study="lobby")


async def lobby_server(tmp_path: Path, inputs: Any) -> Any:
    """``xvr serve`` without a participant; data in ``tmp_path/raw``, ledgers in ``.../ledger``."""
    (tmp_path / "ledger").mkdir(exist_ok=True)
    return await start_lobby_server(
        inputs, data_dir=tmp_path / "raw", ledger_dir=tmp_path / "ledger", token=TOKEN
    )


@pytest.mark.network
def test_the_console_chooses_starts_and_after_an_abort_starts_the_next(
    tmp_path: Path, inputs: Any
) -> None:
    data_dir, ledger_dir = tmp_path / "raw", tmp_path / "ledger"

    async def scenario() -> None:
        server = await lobby_server(tmp_path, inputs)
        hub = server.hub
        events = hub.subscribe()
        snapshot = hub.snapshot()
        assert snapshot["sessions"] == []
        card = snapshot["lobby"]
        assert card["study"] == "lobby" and card["running"] is None
        assert card["proposal"]["participant"] == "P001"
        assert card["proposal"]["source"] == FROM_LEDGER
        assert card["proposal"]["order"] == plan_for(inputs, 1).outline()["order"]

        early = await first_reply(server.url, hello())
        assert early["type"] == "refused" and early["code"] == "not_started"
        assert "console" in early["reason"]
        wait = asyncio.ensure_future(server.wait_done())
        for _ in range(10):  # let the waiter run up to what it waits on, with no clock
            await asyncio.sleep(0)
        assert not wait.done()  # no session yet is not "every session is done"

        other = await hub.setup("propose", study="pilot", participant="p5")
        assert other["ok"] and other["proposal"]["participant"] == "P005"
        assert other["proposal"]["source"] == ENTERED
        assert other["proposal"]["order"] == plan_for(inputs, 5).outline()["order"]
        bad = await hub.setup("start", study="../elsewhere", participant=None)
        assert not bad["ok"] and "folder name" in bad["reason"]
        assert server.runtimes == []

        started = await hub.setup("start", study="lobby", participant=None)
        assert started["ok"] and started["proposal"]["participant"] == "P001"
        (runtime,) = server.runtimes
        assert runtime.participant == "P001" and runtime.session.state.phase is Phase.CONSENT
        assert Ledger(ledger_dir / "lobby.jsonl").state().status(1) is Status.IN_PROGRESS
        assert hub.snapshot()["lobby"]["running"] == "P001"
        kinds = []
        while not events.empty():
            kinds.append(events.get_nowait())
        assert {"kind": "lobby", "participant": None, "started": "P001"} in kinds
        waiting = {"kind": "headset_waiting", "participant": None, "device_id": "pytest"}
        assert waiting in kinds  # the early headset, shown on the console's card

        second = await hub.setup("start", study="lobby", participant="P002")
        assert not second["ok"] and "P001 is running" in second["reason"]
        assert len(server.runtimes) == 1

        welcome = await first_reply(server.url, hello())
        assert welcome["type"] == "welcome" and welcome["participant"] == "P001"

        aborted = await hub.control("abort", reason="declined", participant="P001")
        assert aborted["ok"] and runtime.finished == "aborted"
        await asyncio.wait_for(wait, 5)  # xvr serve --exit-when-done stops here
        between = await first_reply(server.url, hello())  # a fresh headset, between sessions
        assert between["code"] == "not_started"
        assert Ledger(ledger_dir / "lobby.jsonl").state().status(1) is Status.FREE
        again = await hub.setup("start", study="lobby", participant=None)
        assert again["ok"] and again["proposal"]["participant"] == "P001"  # the freed number
        assert len(server.runtimes) == 2
        # The first attempt's recording was moved aside whole, not overwritten.
        assert (data_dir / "lobby" / "aborted" / "P001-1" / "session.json").is_file()
        assert again["proposal"]["moved_aside"] == str(data_dir / "lobby" / "aborted" / "P001-1")
        assert started["proposal"]["moved_aside"] is None
        # A headset that kept the aborted session's id goes on to the new one.
        resumed = await first_reply(server.url, hello(session_id=runtime.session_id))
        assert resumed["session_id"] == server.runtimes[1].session_id
        await server.stop()

    run(scenario())


def session_starts(folder: Path) -> list[tuple[str, dict[str, Any]]]:
    """Who started each run of a recorded session, and the ``session_start`` payload."""
    events = read_table(folder, "events").to_pylist()
    return [(e["source"], json.loads(e["payload"])) for e in events if e["kind"] == "session_start"]


@pytest.mark.network
def test_an_interrupted_session_is_resumed_from_the_console(tmp_path: Path, inputs: Any) -> None:
    ledger_dir = tmp_path / "ledger"

    async def scenario() -> None:
        server = await lobby_server(tmp_path, inputs)
        assert (await server.hub.setup("start", study="lobby"))["ok"]
        await server.hub.control("consent", note="signed", participant="P001")
        await server.stop()  # a crash: the session stays in progress
        server = await lobby_server(tmp_path, inputs)
        proposal = server.hub.snapshot()["lobby"]["proposal"]
        # The interrupted P001 is proposed first, with how far it got ...
        assert (proposal["participant"], proposal["resume"]) == ("P001", True)
        assert proposal["source"] == INTERRUPTED and proposal["problem"] is None
        total = inputs.protocol.design.training_trials + len(inputs.protocol.conditions)
        assert [(i["participant"], i["trials_done"], i["trials_total"])
                for i in proposal["interrupted"]] == [("P001", 0, total)]  # fmt: skip
        assert (await server.hub.setup("start", study="lobby"))["ok"]
        (runtime,) = server.runtimes  # ... and resumed past its consent
        assert runtime.session.state.consent_confirmed
        assert runtime.session.state.phase is not Phase.CONSENT
        assert Ledger(ledger_dir / "lobby.jsonl").state().in_progress == (1,)
        assert runtime.snapshot()["participant_source"] == INTERRUPTED + ", resumed"
        await server.stop()

    run(scenario())
    assert session_starts(tmp_path / "raw" / "lobby" / "P001") == [
        ("console", {"participant_source": FROM_LEDGER, "resumed": False}),
        ("console", {"participant_source": INTERRUPTED, "resumed": True}),
    ]


@pytest.mark.network
def test_the_command_line_starts_through_the_same_sequence_with_resume_stated(
    tmp_path: Path, inputs: Any
) -> None:
    """``xvr serve --participant P [--resume]``: SessionLobby.start with resume given, not
    guessed; an interrupted session is resumed only when asked, and the start is the server's."""
    cli = "--participant on the command line"

    async def scenario() -> None:
        server = await lobby_server(tmp_path, inputs)
        assert (await server.hub.setup("start", study="lobby"))["ok"]
        await server.stop()  # a crash: P001 stays in progress
        server = await lobby_server(tmp_path, inputs)
        lobby = server.hub.lobby
        with pytest.raises(LobbyError, match="in progress in the order ledger; resume"):
            await lobby.start("lobby", "1", resume=False, source=cli, by="server")
        with pytest.raises(LobbyError, match="nothing of P002 is recorded to resume"):
            await lobby.start("lobby", "2", resume=True, source=cli, by="server")
        assert server.runtimes == []
        started = await lobby.start("lobby", "1", resume=True, source=cli, by="server")
        assert (started["participant"], started["resume"], started["source"]) == ("P001", True, cli)
        (runtime,) = server.runtimes
        assert runtime.snapshot()["participant_source"] == cli + ", resumed"
        await server.stop()

    run(scenario())
    assert session_starts(tmp_path / "raw" / "lobby" / "P001") == [
        ("console", {"participant_source": FROM_LEDGER, "resumed": False}),
        ("server", {"participant_source": cli, "resumed": True}),
    ]
    ledger = Ledger(tmp_path / "ledger" / "lobby.jsonl")
    assert [e.action for e in ledger.events()] == ["assign"]  # a resume assigns nothing


@pytest.mark.network
def test_an_interrupted_session_given_up_frees_its_number(tmp_path: Path, inputs: Any) -> None:
    ledger_file = tmp_path / "ledger" / "lobby.jsonl"

    async def scenario() -> None:
        server = await lobby_server(tmp_path, inputs)
        assert (await server.hub.setup("start", study="lobby"))["ok"]
        await server.stop()  # a crash before consent
        server = await lobby_server(tmp_path, inputs)
        no_reason = await server.hub.setup("abort", study="lobby", participant="P001")
        assert not no_reason["ok"] and "reason" in no_reason["reason"]
        assert Ledger(ledger_file).state().in_progress == (1,)  # nothing changed
        free = await server.hub.setup("abort", study="lobby", participant="P002", reason="x")
        assert not free["ok"] and "not in progress" in free["reason"]
        # A number in progress with nothing recorded is listed too (after the interrupted one),
        # cannot be resumed, and can be freed.
        Ledger(ledger_file).assign(3)
        listed = (await server.hub.setup("propose", study="lobby"))["proposal"]["interrupted"]
        assert [(i["participant"], i["resumable"]) for i in listed] == [
            ("P001", True),
            ("P003", False),
        ]
        assert "nothing is recorded" in listed[1]["problem"]
        assert (await server.hub.setup("abort", study="lobby", participant="3", reason="no"))["ok"]
        assert Ledger(ledger_file).state().status(3) is Status.FREE
        answer = await server.hub.setup(
            "abort", study="lobby", participant="P001", reason="participant left"
        )
        assert answer["ok"], answer
        assert answer["proposal"]["interrupted"] == []
        assert (answer["proposal"]["participant"], answer["proposal"]["resume"]) == ("P001", False)
        assert Ledger(ledger_file).state().status(1) is Status.FREE
        assert (await server.hub.setup("start", study="lobby"))["ok"]  # the number, anew
        await server.stop()

    run(scenario())
    aborted = tmp_path / "raw" / "lobby" / "aborted" / "P001-1"
    assert json.loads((aborted / "session.json").read_text())["status"] == "aborted"
    controls = [
        json.loads(e["payload"]) for e in read_table(aborted, "events").to_pylist()
        if e["kind"] == "control"
    ]  # fmt: skip
    assert controls == [{"action": "abort", "reason": "participant left", "interrupted": True}]


@pytest.mark.network
def test_a_second_server_of_the_study_is_refused_until_the_first_stops(
    tmp_path: Path, inputs: Any
) -> None:
    from study.server.errors import StudyBusyError

    async def scenario() -> None:
        first = await lobby_server(tmp_path, inputs)
        with pytest.raises(StudyBusyError, match=rf"pid {os.getpid()} .*:{first.port}"):
            await lobby_server(tmp_path, inputs)
        # Another study typed into the first server's console is refused while a second owns it.
        other = await start_lobby_server(
            replace(inputs, study="other"),
            data_dir=tmp_path / "raw", ledger_dir=tmp_path / "ledger", token=TOKEN,
        )  # fmt: skip
        proposal = (await first.hub.setup("propose", study="other"))["proposal"]
        assert "already served by another xvr serve" in proposal["problem"]
        refused = await first.hub.setup("start", study="other")
        assert not refused["ok"] and f":{other.port}" in refused["reason"]
        await other.stop()
        assert (await first.hub.setup("start", study="other"))["ok"]
        await first.stop()
        second = await lobby_server(tmp_path, inputs)  # freed at stop
        await second.stop()

    run(scenario())


@pytest.mark.network
def test_a_server_started_with_its_sessions_has_no_lobby(tmp_path: Path, inputs: Any) -> None:
    from study.server.launch import start_study_server

    async def scenario() -> None:
        server = await start_study_server("lobby", [1], data_dir=None, inputs=inputs)
        assert "lobby" not in server.hub.snapshot()
        answer = await server.hub.setup("start", study="lobby", participant="2")
        assert not answer["ok"] and answer["code"] == "no_lobby"
        assert "start_study_server" in answer["reason"] and "xvr serve" in answer["reason"]
        await server.stop()

    run(scenario())


@pytest.mark.slow
@pytest.mark.network
def test_after_a_completed_session_the_next_participant_is_started(
    tmp_path: Path, inputs: Any
) -> None:
    from study.sim.headset import HeadsetCore
    from study.sim.link import HeadsetOptions, run_headset
    from study.sim.participant import SimulatedParticipant, load_model

    ledger_dir = tmp_path / "ledger"

    async def scenario() -> None:
        server = await lobby_server(tmp_path, inputs)
        person = SimulatedParticipant.create(load_model(), seed=0, number=1)
        core = HeadsetCore(person, protocol=inputs.protocol, settings=inputs.settings)
        options = HeadsetOptions(url=server.url, token=TOKEN, speed=1e6)
        headset = asyncio.ensure_future(run_headset(core, options))  # early: it waits
        assert (await server.hub.setup("start", study="lobby"))["ok"]
        await server.hub.control("consent", note="signed", participant="P001")
        stats = await asyncio.wait_for(headset, 50)
        assert core.finished == "done" and stats.errors == []
        assert server.runtimes[0].finished == "completed"
        ledger = Ledger(ledger_dir / "lobby.jsonl")
        assert ledger.state().status(1) is Status.COMPLETED
        assert server.hub.snapshot()["lobby"]["proposal"]["participant"] == "P002"
        assert (await server.hub.setup("start", study="lobby"))["ok"]
        # The same headset, still holding P001's session id, is given P002's session.
        welcome = await first_reply(server.url, hello(session_id=core.session_id))
        assert welcome["participant"] == "P002" and welcome["resumed"] is False
        assert ledger.state().in_progress == (2,)
        await server.stop()

    run(scenario())


def test_of_two_servers_starting_one_participant_at_once_the_loser_leaves_no_folder(
    tmp_path: Path, inputs: Any
) -> None:
    """One data root (one ledger), two data folders: both propose P001 before either assigns."""

    async def scenario() -> None:
        ledger_dir = tmp_path / "ledger"
        ledger_dir.mkdir()
        servers = [
            await start_lobby_server(
                inputs, data_dir=tmp_path / name, ledger_dir=ledger_dir, token=TOKEN, port=0
            )
            for name in ("raw-a", "raw-b")
        ]
        winner, loser = (server.hub.lobby for server in servers)
        stale = loser.propose("lobby", "P001")  # the loser checked before the winner assigned
        await winner.start("lobby", "P001")
        loser.propose = lambda *args, **kwargs: dict(stale)  # type: ignore[method-assign]
        with pytest.raises(LobbyError, match="P001 was taken in the order ledger"):
            await loser.start("lobby", "P001")
        assert not (tmp_path / "raw-b" / "lobby" / "P001").exists()
        assert servers[1].runtimes == []
        state = Ledger(ledger_dir / "lobby.jsonl").state()
        assert state.status(1) is Status.IN_PROGRESS  # the winner's, untouched
        for server in servers:
            await server.stop()

    run(scenario())
