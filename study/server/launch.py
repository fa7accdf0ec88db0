"""From files to a running server: protocol, scenarios, policy, plan, recorder, ledger.

:func:`start_study_server` is the entry point for anything that needs a real
server in-process (``xvr serve``, ``xvr simulate``, tests): it opens one
session per participant (refusing to write over recorded data unless
``resume``), starts listening and returns the :class:`~study.server.app.StudyServer`
with its bound ``port``, ``url`` and pairing ``token``.
"""

from __future__ import annotations

import errno
import hashlib
import logging
import secrets
import ssl
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from study.errors import StudyError
from study.nav.settings import NavSettings
from study.participants import parse_participant_number, participant_label
from study.protocol import DEFAULT_PROTOCOL_PATH, Protocol, load_protocol
from study.server.app import ConsoleRoutes, StudyServer
from study.server.codec import PROTOCOL_VERSION
from study.server.controls import ControlAction
from study.server.errors import InputsMismatchError, PortInUseError, ServeError
from study.server.handshake import ServerConfig, new_token
from study.server.hub import SessionHub
from study.server.ownership import StudyLock, port_in_use_message, port_is_free
from study.server.plan import (
    FormItem,
    PlannedQuestionnaire,
    PlannedTrial,
    SessionPlan,
    build_plan,
)
from study.server.runtime import SessionRuntime
from study.server.session import (
    ExplainerLike,
    Phase,
    Session,
    SessionContext,
    SessionState,
    initial_state,
    resumed_state,
)

log = logging.getLogger("study.server")


def parse_participant(text: str | int) -> int:
    """``P007``, ``p7`` or ``7`` -> 7 (:func:`study.participants.parse_participant_number`)."""
    try:
        return parse_participant_number(text)
    except StudyError as exc:
        raise ServeError(str(exc)) from None


def file_hash(path: Path) -> str:
    """SHA-256 of a file's bytes, as recorded in session.json."""
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class StudyInputs:
    """Everything the sessions of one server share, loaded once."""

    study: str
    protocol: Protocol
    settings: NavSettings
    scenario_set: Any
    scenario_hash: str
    explainer: ExplainerLike
    policy_hash: str
    study_seed: int
    clock_speed: float = 1.0
    """``xvr serve --clock-speed``: robot time and the hold at K x real time (tests, pilots)."""


def check_clock_speed(clock_speed: float) -> float:
    """A clock speed K > 0 (finite), or :class:`ServeError` naming what is wrong."""
    if not (isinstance(clock_speed, int | float) and 0 < clock_speed < float("inf")):
        raise ServeError(
            f"--clock-speed {clock_speed!r} must be a positive number (1 for a real study; "
            "e.g. 10 for a quick pilot: the robot and the hold run 10 x faster)"
        )
    return float(clock_speed)


def load_inputs(
    study: str,
    *,
    protocol_path: str | Path = DEFAULT_PROTOCOL_PATH,
    scenarios_path: str | Path | None = None,
    policy_dir: str | Path | None = None,
    study_seed: int | None = None,
) -> StudyInputs:
    """Load and check the protocol, scenario set and policy (raises StudyError subclasses)."""
    from study.design import DEFAULT_SCENARIOS_PATH, load_scenarios
    from study.policy.network import DEFAULT_POLICY_DIR, load_policy
    from study.xai import Explainer

    protocol = load_protocol(protocol_path)
    settings = protocol.nav
    scenarios_file = Path(scenarios_path or DEFAULT_SCENARIOS_PATH)
    scenario_set = load_scenarios(scenarios_file)
    policy = load_policy(policy_dir or DEFAULT_POLICY_DIR)
    problems = scenario_mismatches(protocol, scenario_set)
    if problems:
        raise InputsMismatchError(
            f"{scenarios_file} was not made for the protocol {protocol.source}: "
            + "; ".join(problems)
            + ". Sessions would run under a protocol hash that does not describe them: "
            "regenerate the scenario set for this protocol (xvr design generate --seed "
            f"{scenario_set.seed} --protocol {protocol.source} --out FOLDER, then "
            "--scenarios FOLDER/scenarios.json), or serve with the protocol the file was made with"
        )
    if scenario_set.policy_hash != policy.content_hash:
        log.warning(
            "%s was generated with another policy (%s) than this server uses (%s): "
            "its expected ground truth may differ from the live one",
            scenarios_file,
            scenario_set.policy_hash,
            policy.content_hash,
        )
    return StudyInputs(
        study=study,
        protocol=protocol,
        settings=settings,
        scenario_set=scenario_set,
        scenario_hash=file_hash(scenarios_file),
        explainer=Explainer(policy.actor, settings, protocol.attribution),
        policy_hash=policy.content_hash,
        study_seed=scenario_set.seed if study_seed is None else study_seed,
    )


def scenario_mismatches(protocol: Protocol, scenario_set: Any) -> list[str]:
    """How a scenario set disagrees with the protocol it is served with (empty: it fits).

    The counts the file was built for (study scenarios, sets and their size,
    training scenarios, objects per scenario) are compared first,
    then the protocol content hash the file records.
    """
    design = protocol.design
    sets = scenario_set.sets
    scenarios = (*scenario_set.training, *scenario_set.study)
    counts = [
        ("study scenarios", protocol.study_trials, len(scenario_set.study)),
        ("scenario sets (one per condition)", protocol.blocks, len(sets)),
        ("training scenarios", design.training_trials, len(scenario_set.training)),
    ]
    problems = [
        f"the protocol asks for {wanted} {what}, the file has {found}"
        for what, wanted, found in counts
        if wanted != found
    ]
    sizes = sorted({len(ids) for ids in sets})
    if sizes and sizes != [design.trials_per_block]:
        problems.append(
            f"the protocol's trials_per_block is {design.trials_per_block}, the file's sets "
            f"hold {', '.join(map(str, sizes))} scenarios"
        )
    objects = sorted({len(s.scene.obstacles) for s in scenarios})
    if objects and objects != [design.objects_per_scenario]:
        problems.append(
            f"the protocol's objects_per_scenario is {design.objects_per_scenario}, the file's "
            f"scenarios have {', '.join(map(str, objects))}"
        )
    if scenario_set.protocol_hash != protocol.content_hash:
        problems.append(
            f"the file records protocol hash {scenario_set.protocol_hash}, this protocol's is "
            f"{protocol.content_hash}"
        )
    return problems


def plan_for(inputs: StudyInputs, participant: int) -> SessionPlan:
    """The participant's session plan from the design's counterbalancing."""
    from study.design import participant_plan

    conditions = tuple(c.name for c in inputs.protocol.conditions)
    design = participant_plan(
        participant, inputs.scenario_set, inputs.study_seed, conditions=conditions
    )
    by_id = {s.id: s for s in (*inputs.scenario_set.training, *inputs.scenario_set.study)}
    return build_plan(inputs.protocol, design, by_id, study=inputs.study)


def resume_progress(ctx: SessionContext, resume_point: Any) -> SessionState:
    """The state before start of a resumed participant, from the recorder's ResumePoint."""
    anything_recorded = bool(resume_point.trials) or resume_point.interrupted is not None

    def done(item: object) -> bool:
        if isinstance(item, PlannedTrial):
            return bool(resume_point.is_done(item.phase, item.trial_index))
        if isinstance(item, PlannedQuestionnaire):
            return item.block in resume_point.questionnaire_blocks
        assert isinstance(item, FormItem)
        if item.form == "demographics":
            return bool(resume_point.demographics_done)
        if item.form == "instructions":
            return anything_recorded
        return bool(resume_point.freeform_done)

    def attempts(trial: PlannedTrial) -> int:
        return int(resume_point.next_attempt(trial.phase, trial.trial_index))

    return resumed_state(
        ctx, done, attempts, consent_confirmed=bool(resume_point.consent_confirmed)
    )


def open_runtime(
    inputs: StudyInputs,
    participant: int,
    hub: SessionHub,
    *,
    data_dir: str | Path | None,
    resume: bool,
    on_finish: Callable[[int, str, str | None], None] | None = None,
) -> SessionRuntime:
    """One participant's session with its recorder (``data_dir=None``: nothing recorded)."""
    plan = plan_for(inputs, participant)
    label = participant_label(participant)
    ctx = SessionContext(
        inputs.protocol,
        plan,
        inputs.explainer,
        inputs.settings,
        f"{inputs.study}/{label}/{secrets.token_hex(4)}",
        clock_speed=inputs.clock_speed,
    )
    recorder = None
    state = initial_state()
    clock = None
    if data_dir is not None:
        from study.recording.writer import SessionRecorder

        info = {
            "protocol_hash": inputs.protocol.content_hash,
            "policy_hash": inputs.policy_hash,
            "scenario_set_hash": inputs.scenario_hash,
            "block_order": list(plan.block_order),
            "seeds": {"study_seed": inputs.study_seed, "scenario_seed": inputs.scenario_set.seed},
            "participant_number": participant,
            "headset_protocol": PROTOCOL_VERSION,
            "clock_speed": inputs.clock_speed,
        }
        recorder = SessionRecorder.open(data_dir, inputs.study, label, info=info, resume=resume)
        clock = recorder.now
        # Every run of the session says its clock speed (session.json keeps the first run's).
        recorder.log_event("server", "clock_speed", {"clock_speed": inputs.clock_speed})
        if resume:
            state = resume_progress(ctx, recorder.resume_point)
    session = Session(ctx, state)
    runtime = SessionRuntime(session, recorder=recorder, hub=hub, clock=clock)
    if on_finish is not None:
        runtime.on_finish = lambda status: on_finish(
            participant, status, runtime.session.state.abort_reason
        )
    hub.add_session(runtime)
    return runtime


def note_start(runtime: SessionRuntime, participant_source: str, *, by: str, resumed: bool) -> None:
    """Say where the participant came from: on the console and in the event log.

    ``by`` is who started the session (``console``, or ``server`` for the
    command line); the event is ``kind = session_start`` with
    ``participant_source`` and ``resumed``.
    """
    runtime.participant_source = participant_source + (", resumed" if resumed else "")
    if runtime.recorder is not None:
        runtime.recorder.log_event(
            by,
            "session_start",
            {"participant_source": participant_source, "resumed": resumed},
            t=runtime.clock(),
        )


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
) -> StudyServer:
    """Open one session per participant, start listening, return the running server.

    ``console`` mounts the experimenter console (``study.console.add_console_routes``;
    ``xvr serve`` passes it, a server without one has no console page).

    ``clock_speed`` (default: the inputs', 1.0) is ``xvr serve --clock-speed``.

    ``port=0`` binds any free port (read ``server.port``); ``token=None``
    generates a pairing token (read ``server.token``). ``data_dir=None``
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
        config = ServerConfig(
            token or new_token(), host, port, heartbeat_s, timeout_s, ssl_context=ssl_context
        )
        server = StudyServer(runtimes, hub, config, protocol=inputs.protocol, console=console)
        await listen(server, data_dir, lock)
    except BaseException:
        if lock is not None:
            lock.release()
        raise
    return server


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
) -> StudyServer:
    """Listen with no session: the experimenter chooses and starts one in ``console``.

    ``inputs.study`` is the study the console proposes first (any other may be
    typed in); see :mod:`study.server.lobby`. Headsets that connect before a
    session starts are refused with ``not_started`` and connect again. The
    server owns ``inputs.study`` (its lock, :mod:`study.server.ownership`) from
    now on, and every other study it starts a session of, until it stops.
    """
    from study.server.lobby import SessionLobby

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
        config = ServerConfig(
            token or new_token(), host, port, heartbeat_s, timeout_s, ssl_context=ssl_context
        )
        server = StudyServer(
            [], hub, config, protocol=inputs.protocol, sessions_from_console=True, console=console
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
