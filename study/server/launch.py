"""From inputs to a running server: its sessions, its port, its study lock, its lobby.

:func:`start_study_server` is the entry point for anything that needs a real
server in-process (``xvr serve``, ``xvr simulate``, tests): it opens one
session per participant (refusing to write over recorded data unless
``resume``), starts listening and returns the :class:`~study.server.app.StudyServer`
with its bound ``port``, ``url`` and pairing ``token``; :func:`start_lobby_server`
listens with no session, for the console to start one. Loading the inputs and
opening one session is :mod:`study.server.opening` (its names are importable
from here too).
"""

from __future__ import annotations

import errno
import logging
import ssl
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from study.protocol import DEFAULT_PROTOCOL_PATH
from study.sansio.controls import ControlAction
from study.sansio.handshake import ServerConfig, new_token
from study.sansio.session import Phase
from study.server.app import ConsoleRoutes, PageRoutes, StudyServer
from study.server.errors import PortInUseError, ServeError
from study.server.hub import SessionHub
from study.server.lobby import SessionLobby
from study.server.opening import (
    StudyInputs,
    check_clock_speed,
    file_hash,
    load_inputs,
    note_start,
    open_runtime,
    parse_participant,
    plan_for,
    resume_progress,
    scenario_mismatches,
)
from study.server.ownership import StudyLock, port_in_use_message, port_is_free

log = logging.getLogger("study.server")

__all__ = [
    "StudyInputs",
    "check_clock_speed",
    "check_port",
    "confirm_consent",
    "file_hash",
    "listen",
    "load_inputs",
    "note_start",
    "open_runtime",
    "parse_participant",
    "plan_for",
    "resume_progress",
    "scenario_mismatches",
    "start_lobby_server",
    "start_study_server",
]


async def start_study_server(
    study: str,
    participants: Sequence[int | str],
    *,
    data_dir: str | Path | None,
    resume: bool = False,
    host: str = "127.0.0.1",
    port: int = 0,
    token: str | None = None,
    protocol_path: str | Path = DEFAULT_PROTOCOL_PATH,
    scenarios_path: str | Path | None = None,
    policy_dir: str | Path | None = None,
    study_seed: int | None = None,
    inputs: StudyInputs | None = None,
    on_finish: Callable[[int, str, str | None], None] | None = None,
    heartbeat_s: float = 1.0,
    timeout_s: float = 10.0,
    ssl_context: ssl.SSLContext | None = None,
    study_lock: StudyLock | None = None,
    clock_speed: float | None = None,
    console: ConsoleRoutes | None = None,
    client: PageRoutes | None = None,
    console_token: str | None = None,
) -> StudyServer:
    """Open one session per participant, start listening, return the running server.

    ``console`` mounts the experimenter console (``study.console.add_console_routes``),
    ``client`` the participant's page (``study.client.add_client_routes``); ``xvr serve``
    passes both, a server without them serves the headset socket only.

    ``clock_speed`` (default: the inputs', 1.0) is ``xvr serve --clock-speed``.

    ``port=0`` binds any free port (read ``server.port``); ``token=None``
    generates a pairing token (read ``server.token``), ``console_token=None`` a
    console token (``server.console_token``, ``server.console_url(host)``). ``data_dir=None``
    records nothing; ``ssl_context`` (``study.server.certificate``) serves
    HTTPS and WSS. Raises a :class:`~study.errors.StudyError` (e.g. the
    recorder's ``ParticipantExistsError``) before binding if a session
    cannot be opened, :class:`~study.server.errors.StudyBusyError` if another
    process owns the study (:mod:`study.server.ownership`; ``study_lock``: one
    the caller took already, handed to the server), and
    :class:`~study.server.errors.PortInUseError` if the port is taken. The
    study's lock is held until ``server.stop()``.
    """
    if not participants:
        raise ServeError("no participant to serve; pass at least one")
    inputs = inputs or load_inputs(
        study,
        protocol_path=protocol_path,
        scenarios_path=scenarios_path,
        policy_dir=policy_dir,
        study_seed=study_seed,
    )
    if clock_speed is not None:
        inputs = replace(inputs, clock_speed=check_clock_speed(clock_speed))
    hub = SessionHub(study)
    numbers = [parse_participant(p) for p in participants]
    if len(set(numbers)) != len(numbers):
        raise ServeError(f"participants {numbers} repeat a number; each needs its own session")
    check_port(host, port, data_dir)
    lock = study_lock or (
        None if data_dir is None else StudyLock.acquire(data_dir, study, host=host, port=port)
    )
    try:
        runtimes = [
            open_runtime(inputs, p, hub, data_dir=data_dir, resume=resume, on_finish=on_finish)
            for p in numbers
        ]
        config = network_config(
            token, host, port, heartbeat_s, timeout_s, ssl_context, console_token
        )
        server = StudyServer(
            runtimes, hub, config, protocol=inputs.protocol, console=console, client=client
        )
        await listen(server, data_dir, lock)
    except BaseException:
        if lock is not None:
            lock.release()
        raise
    return server


def network_config(
    token: str | None,
    host: str,
    port: int,
    heartbeat_s: float,
    timeout_s: float,
    ssl_context: ssl.SSLContext | None,
    console_token: str | None,
    allowed_hosts: Sequence[str] = (),
) -> ServerConfig:
    """The server's network settings; a pairing or console token not given is made fresh."""
    return ServerConfig(
        token or new_token(),
        host,
        port,
        heartbeat_s,
        timeout_s,
        ssl_context=ssl_context,
        console_token=console_token or new_token(),
        allowed_hosts=tuple(allowed_hosts),
    )


def check_port(host: str, port: int, data_dir: str | Path | None) -> None:
    """Raise :class:`PortInUseError` (who holds it, and ``--port 0``) unless the port is free."""
    if not port_is_free(host, port):
        raise PortInUseError(port_in_use_message(host, port, data_dir))


async def listen(server: StudyServer, data_dir: str | Path | None, lock: StudyLock | None) -> None:
    """Bind and start ``server``; the study ``lock`` records its port and is freed at stop."""
    try:
        await server.start()
    except OSError as exc:
        if exc.errno != errno.EADDRINUSE:
            raise
        await server.stop()
        raise PortInUseError(
            port_in_use_message(server.config.host, server.config.port, data_dir)
        ) from None
    if lock is not None:
        assert server.port is not None
        lock.update(port=server.port)
        server.on_stop.append(lock.release)


async def start_lobby_server(
    inputs: StudyInputs,
    *,
    data_dir: str | Path,
    ledger_path: Callable[[str], Path] | None = None,
    ledger_dir: Path | None = None,
    host: str = "127.0.0.1",
    port: int = 0,
    token: str | None = None,
    heartbeat_s: float = 1.0,
    timeout_s: float = 10.0,
    ssl_context: ssl.SSLContext | None = None,
    study_lock: StudyLock | None = None,
    console: ConsoleRoutes | None = None,
    client: PageRoutes | None = None,
    console_token: str | None = None,
    allowed_hosts: Sequence[str] = (),
) -> StudyServer:
    """Listen with no session: the experimenter chooses and starts one in ``console``.

    ``allowed_hosts``: DNS names beyond this computer's own that requests may name in
    ``Host`` (``xvr serve --allow-host``).

    ``inputs.study`` is the study the console proposes first (any other may be
    typed in); see :mod:`study.server.lobby`. Headsets that connect before a
    session starts are refused with ``not_started`` and connect again. The
    server owns ``inputs.study`` (its lock, :mod:`study.server.ownership`) from
    now on, and every other study it starts a session of, until it stops.
    """
    check_port(host, port, data_dir)
    lock = study_lock or StudyLock.acquire(data_dir, inputs.study, host=host, port=port)
    try:
        hub = SessionHub(inputs.study)
        lobby = SessionLobby(
            inputs,
            hub,
            data_dir=Path(data_dir),
            default_study=inputs.study,
            ledger_path=ledger_path,
            ledger_dir=ledger_dir,
        )
        config = network_config(
            token, host, port, heartbeat_s, timeout_s, ssl_context, console_token, allowed_hosts
        )
        server = StudyServer(
            [],
            hub,
            config,
            protocol=inputs.protocol,
            sessions_from_console=True,
            console=console,
            client=client,
        )
        lobby.server = server
        lobby.locks[inputs.study] = lock
        hub.lobby = lobby
        await listen(server, data_dir, lock)
    except BaseException:
        lock.release()
        raise
    server.on_stop.append(lobby.release_locks)
    return server


async def confirm_consent(server: StudyServer, note: str) -> None:
    """Confirm consent for every session still waiting for it, as a scripted experimenter.

    For simulated studies and tests; a real session's consent is confirmed in
    the console. ``note`` is recorded with the confirmation (say who scripted it).
    """
    for runtime in server.runtimes:
        if runtime.session.state.phase is Phase.CONSENT:
            answer = await runtime.control(ControlAction.CONSENT, None, note)
            if not answer["ok"]:
                raise ServeError(f"{runtime.participant}: consent not applied: {answer['reason']}")
