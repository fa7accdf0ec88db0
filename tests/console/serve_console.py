"""Run by the console's server-kill test: the real server with its console, in its own process.

Usage: ``python -m tests.console.serve_console ROOT PROTOCOL PORT TOKEN [--resume]`` (TOKEN is
both the pairing and the console token); prints
``ready`` once listening and serves until its standard input closes (or it is killed), so the
console stays live after the session ends. Consent is the console's to confirm, as in
``xvr serve``.
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

from study.console import add_console_routes
from study.server.launch import start_study_server
from tests.fixtures import synthetic_inputs


async def serve(root: Path, protocol: Path, port: int, token: str, resume: bool) -> None:
    inputs = synthetic_inputs(protocol, study="consoletest")
    server = await start_study_server(
        inputs.study,
        [1],
        data_dir=root,
        resume=resume,
        port=port,
        token=token,
        inputs=inputs,
        console=add_console_routes,
        console_token=token,  # kept across the restart, as xvr serve keeps it
    )
    print("ready", flush=True)
    try:
        await asyncio.to_thread(sys.stdin.read)
    finally:
        await server.stop()


if __name__ == "__main__":
    root, protocol, port, token = sys.argv[1:5]
    asyncio.run(serve(Path(root), Path(protocol), int(port), token, "--resume" in sys.argv))
