"""Run by the server-kill test: the real server on the small test study, in its own process.

Usage: ``python -m tests.sim.serve_small ROOT PROTOCOL PORT TOKEN [--resume]``; prints
``ready`` once listening and serves until every session is done (or it is killed).
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

from study.server.launch import confirm_consent, start_study_server
from tests.fixtures import synthetic_inputs


async def serve(root: Path, protocol: Path, port: int, token: str, resume: bool) -> None:
    inputs = synthetic_inputs(protocol)
    server = await start_study_server(
        inputs.study, [1], data_dir=root, resume=resume, port=port, token=token, inputs=inputs
    )
    await confirm_consent(server, "scripted by the server-kill test")
    print("ready", flush=True)
    try:
        await server.wait_done()
    finally:
        await server.stop()


if __name__ == "__main__":
    root, protocol, port, token = sys.argv[1:5]
    asyncio.run(serve(Path(root), Path(protocol), int(port), token, "--resume" in sys.argv))
