"""Test helper process: a study server (with its console) under a hard open-file limit.

Usage: ``python tests/server/limited_server.py FILES``. Sets ``RLIMIT_NOFILE``
to FILES for both the soft and the hard limit (so nothing can raise it), serves
one session on a free loopback port, prints ``{"port", "console_token"}`` as one
JSON line, and stops when its standard input closes.
"""

from __future__ import annotations

import asyncio
import json
import logging
import resource
import sys

from study.console import add_console_routes
from study.sansio.handshake import ServerConfig
from study.sansio.session import Session
from study.server.app import StudyServer
from study.server.hub import SessionHub
from study.server.runtime import SessionRuntime
from tests.server.helpers import TOKEN, context


async def serve(files: int) -> None:
    resource.setrlimit(resource.RLIMIT_NOFILE, (files, files))
    hub = SessionHub("edge")
    runtime = SessionRuntime(Session(context(trials_per_block=1)), recorder=None, hub=hub)
    hub.add_session(runtime)
    config = ServerConfig(token=TOKEN, port=0)
    server = StudyServer([runtime], hub, config, console=add_console_routes)
    await server.start()
    print(json.dumps({"port": server.port, "console_token": server.console_token}), flush=True)
    await asyncio.get_running_loop().run_in_executor(None, sys.stdin.read)
    await server.stop()


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    asyncio.run(serve(int(sys.argv[1])))
