"""``xvr serve``: run one participant's session for the Quest 3 headset (and the console)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from study.protocol import DEFAULT_PROTOCOL_PATH

if TYPE_CHECKING:
    from study.server.app import StudyServer

LOOPBACK = ("127.0.0.1", "localhost", "::1")
ANY_HOST = ("0.0.0.0", "::", "")


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="run a participant's session: the headset connects over WebSocket",
        description=(
            "Serve participants' sessions to the Quest 3 app (protocols/headset-protocol.md) "
            "and the experimenter console. Without --participant the console chooses the "
            "study and participant (the next one of the order ledger is proposed) and starts "
            "the session. Binds 127.0.0.1 unless --host says otherwise; every headset must "
            "present the pairing token printed at start. Recorded data goes to "
            "DATA_DIR/STUDY/Pnnn and is never overwritten: --resume continues a session after "
            "its last recorded trial."
        ),
    )
    parser.add_argument(
        "--study",
        default=None,
        help="study name, the data and ledger folder (default: the protocol's name)",
    )
    parser.add_argument(
        "--participant",
        help="participant, e.g. P007 or 7, or 'next' for the order ledger's next free one "
        "(default: choose in the console)",
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to bind (0.0.0.0: lab network)"
    )
    parser.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    parser.add_argument(
        "--resume", action="store_true", help="continue a recorded session after its last trial"
    )
    parser.add_argument(
        "--data-dir", type=Path, default=Path("data/raw"), help="recorded data root"
    )
    parser.add_argument("--policy", type=Path, default=None, help="policy folder (data/policy)")
    parser.add_argument(
        "--scenarios", type=Path, default=None, help="scenario file (data/design/scenarios.json)"
    )
    parser.add_argument(
        "--protocol", type=Path, default=DEFAULT_PROTOCOL_PATH, help="study protocol YAML"
    )
    parser.add_argument(
        "--token", default=None, help="pairing token to use (default: a new one, printed)"
    )
    parser.add_argument(
        "--study-seed",
        type=int,
        default=None,
        help="trial-order seed (default: the scenario set's)",
    )
    parser.add_argument(
        "--exit-when-done", action="store_true", help="stop once the (first) session has ended"
    )
    parser.add_argument(
        "--ledger",
        type=Path,
        default=None,
        help="order ledger file of --study (default: data/ledger/STUDY.jsonl)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from study.design import Ledger, default_ledger_path
    from study.protocol import load_protocol
    from study.recording.writer import set_aside_aborted
    from study.server.launch import (
        load_inputs,
        note_start,
        parse_participant,
        start_lobby_server,
        start_study_server,
    )
    from study.server.lobby import (
        admission_problem,
        check_study_name,
        ledger_updater,
        recorded_status,
    )
    from study.server.plan import participant_label

    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    study = check_study_name(args.study or load_protocol(args.protocol).name)

    def ledger_path(name: str) -> Path:
        return Path(args.ledger) if args.ledger and name == study else default_ledger_path(name)

    ledger = Ledger(ledger_path(study))
    inputs_from = {
        "protocol_path": args.protocol,
        "scenarios_path": args.scenarios,
        "policy_dir": args.policy,
        "study_seed": args.study_seed,
    }
    network = {"host": args.host, "port": args.port, "token": args.token}
    if args.participant is None and args.resume:
        raise_usage("--resume needs --participant: say whose session to continue")
    participant: int | None = None
    from_ledger = args.participant is not None and args.participant.strip().lower() == "next"
    if args.participant is not None:
        participant = (
            ledger.state().next_participant()
            if from_ledger
            else parse_participant(args.participant)
        )
        recorded = recorded_status(args.data_dir, study, participant)
        problem = admission_problem(ledger.state(), participant, recorded, resume=args.resume)
        if problem is not None:
            raise_usage(problem)
        if not args.resume:
            folder = args.data_dir / study / participant_label(participant)
            retired = set_aside_aborted(folder)
            if retired is not None:
                print(
                    f"xvr serve: the aborted session of this number moved to {retired}", flush=True
                )

    async def serve() -> int:
        if participant is None:
            inputs = load_inputs(study, **inputs_from)
            server = await start_lobby_server(
                inputs, data_dir=args.data_dir, ledger_path=ledger_path, **network
            )
            print(f"xvr serve: study {study}; no session yet", flush=True)
            assert server.hub.lobby is not None  # start_lobby_server gives the hub its lobby
            proposal = server.hub.lobby.describe()["proposal"]
            print(
                f"  choose the participant in the console (proposed: {proposal['participant']}, "
                f"{proposal['source']})"
                if "participant" in proposal
                else f"  the console cannot propose a participant: {proposal['problem']}",
                flush=True,
            )
        else:
            server = await start_study_server(
                study,
                [participant],
                data_dir=args.data_dir,
                resume=args.resume,
                on_finish=ledger_updater(ledger),
                **inputs_from,
                **network,
            )
            if not args.resume:
                ledger.assign(participant)
            runtime = server.runtimes[0]
            source = (
                "next in the order ledger (--participant next)"
                if from_ledger
                else "--participant on the command line"
            )
            note_start(runtime, source, by="server", resumed=args.resume)
            print(f"xvr serve: study {study}, participant {runtime.participant}", flush=True)
            print(f"  block order: {', '.join(runtime.session.ctx.plan.block_order)}", flush=True)
        print_addresses(server, args.host)
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        loop.add_signal_handler(signal.SIGTERM, stop.set)
        waiters: list[asyncio.Future[Any]] = [asyncio.ensure_future(stop.wait())]
        if args.exit_when_done:
            waiters.append(asyncio.ensure_future(server.wait_done()))
        try:
            await asyncio.wait(waiters, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for waiter in waiters:
                waiter.cancel()
            await server.stop()
        return 0

    return asyncio.run(serve())


def print_addresses(server: StudyServer, bound_host: str) -> None:
    """Where the headset and the console connect, and the pairing token."""
    from study.server.session import Phase

    host = "<this computer's lab-network address>" if bound_host in ANY_HOST else bound_host
    print(f"  headset URL: ws://{host}:{server.port}/ws/headset", flush=True)
    print(f"  pairing token: {server.token}", flush=True)
    local = "127.0.0.1" if bound_host in (*ANY_HOST, *LOOPBACK) else bound_host
    guard = "" if bound_host in LOOPBACK else f"?token={server.token}"
    print(f"  experimenter console: http://{local}:{server.port}/{guard}", flush=True)
    if bound_host not in LOOPBACK:
        print("  (the headset must be on the same network and present this token)", flush=True)
    if any(r.session.state.phase is Phase.CONSENT for r in server.runtimes):
        print("  the session waits until you confirm consent in the console", flush=True)


def raise_usage(message: str) -> None:
    from study.server.launch import ServeError

    raise ServeError(message)


if __name__ == "__main__":
    from study.cli import main

    sys.exit(main(["serve", *sys.argv[1:]]))
