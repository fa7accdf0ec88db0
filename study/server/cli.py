"""``xvr serve``: run one participant's session for the Quest 3 headset (and the console)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from pathlib import Path
from typing import Any

from study.protocol import DEFAULT_PROTOCOL_PATH

LOOPBACK = ("127.0.0.1", "localhost", "::1")
ANY_HOST = ("0.0.0.0", "::", "")


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="run a participant's session: the headset connects over WebSocket",
        description=(
            "Serve one participant's session to the Quest 3 app (protocols/headset-protocol.md). "
            "Binds 127.0.0.1 unless --host says otherwise; every headset must present the "
            "pairing token printed at start. Recorded data goes to DATA_DIR/STUDY/Pnnn and is "
            "never overwritten: --resume continues a session after its last recorded trial."
        ),
    )
    parser.add_argument("--study", required=True, help="study name (the data and ledger folder)")
    parser.add_argument(
        "--participant",
        help="participant, e.g. P007 or 7 (default: the next free one in the order ledger)",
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
        "--exit-when-done", action="store_true", help="stop once the session has ended"
    )
    parser.add_argument(
        "--ledger", type=Path, default=None, help="order ledger file (data/ledger/STUDY.jsonl)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from study.design import Ledger, default_ledger_path
    from study.design.ledger import Status, check_assign
    from study.recording.writer import set_aside_aborted
    from study.server.launch import parse_participant, start_study_server
    from study.server.plan import participant_label
    from study.server.session import Phase

    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    ledger = Ledger(args.ledger or default_ledger_path(args.study))
    if args.participant is None:
        if args.resume:
            raise_usage("--resume needs --participant: say whose session to continue")
        participant = ledger.state().next_participant()
    else:
        participant = parse_participant(args.participant)
    if not args.resume:
        if ledger.state().status(participant) is Status.IN_PROGRESS:
            raise_usage(
                f"participant {participant} is in progress in the order ledger {ledger.path}; "
                "pass --resume to continue the recorded session, or choose another participant"
            )
        check_assign(ledger.state(), participant, force=False, reason=None)
        retired = set_aside_aborted(args.data_dir / args.study / participant_label(participant))
        if retired is not None:
            print(f"xvr serve: the aborted session of this number moved to {retired}", flush=True)

    def finished(number: int, status: str, reason: str | None) -> None:
        if status == "completed":
            ledger.mark_completed(number)
        else:
            ledger.mark_aborted(number, reason or "aborted by the experimenter")

    async def serve() -> int:
        server = await start_study_server(
            args.study,
            [participant],
            data_dir=args.data_dir,
            resume=args.resume,
            host=args.host,
            port=args.port,
            token=args.token,
            protocol_path=args.protocol,
            scenarios_path=args.scenarios,
            policy_dir=args.policy,
            study_seed=args.study_seed,
            on_finish=finished,
        )
        if not args.resume:
            ledger.assign(participant)
        runtime = server.runtimes[0]
        print(f"xvr serve: study {args.study}, participant {runtime.participant}", flush=True)
        print(f"  block order: {', '.join(runtime.session.ctx.plan.block_order)}", flush=True)
        host = "<this computer's lab-network address>" if args.host in ANY_HOST else args.host
        print(f"  headset URL: ws://{host}:{server.port}/ws/headset", flush=True)
        print(f"  pairing token: {server.token}", flush=True)
        local = "127.0.0.1" if args.host in (*ANY_HOST, *LOOPBACK) else args.host
        guard = "" if args.host in LOOPBACK else f"?token={server.token}"
        print(f"  experimenter console: http://{local}:{server.port}/{guard}", flush=True)
        if args.host not in LOOPBACK:
            print("  (the headset must be on the same network and present this token)", flush=True)
        if runtime.session.state.phase is Phase.CONSENT:
            print("  the session waits until you confirm consent in the console", flush=True)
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


def raise_usage(message: str) -> None:
    from study.server.launch import ServeError

    raise ServeError(message)


if __name__ == "__main__":
    from study.cli import main

    sys.exit(main(["serve", *sys.argv[1:]]))
