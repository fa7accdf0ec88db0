"""From files to a running server: protocol, scenarios, policy, plan, recorder, ledger.

:func:`start_study_server` is the entry point for anything that needs a real
server in-process (``xvr serve``, ``xvr simulate``, tests): it opens one
session per participant (refusing to write over recorded data unless
``resume``), starts listening and returns the :class:`~study.server.app.StudyServer`
with its bound ``port``, ``url`` and pairing ``token``.
"""

from __future__ import annotations

import hashlib
import logging
import re
import secrets
import ssl
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from study.errors import StudyError
from study.nav.settings import NavSettings
from study.protocol import DEFAULT_PROTOCOL_PATH, Protocol, load_protocol
from study.server.app import ServerConfig, SessionRuntime, StudyServer, new_token
from study.server.codec import PROTOCOL_VERSION
from study.server.hub import SessionHub
from study.server.plan import (
    FormItem,
    PlannedQuestionnaire,
    PlannedTrial,
    SessionPlan,
    build_plan,
    participant_label,
)
from study.server.session import (
    ControlAction,
    ExplainerLike,
    Phase,
    Session,
    SessionContext,
    SessionState,
    initial_state,
    resumed_state,
)

DEFAULT_DATA_DIR = Path("data/raw")

log = logging.getLogger("study.server")


class ServeError(StudyError):
    """The server cannot start as asked; the message says what to change."""


def parse_participant(text: str | int) -> int:
    """``P007``, ``p7`` or ``7`` -> 7."""
    match = re.fullmatch(r"[Pp]?0*(\d+)", str(text).strip())
    if match is None or int(match.group(1)) < 1:
        raise ServeError(f"participant {text!r} is not like P007 or 7; use a number from 1")
    return int(match.group(1))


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
    settings = NavSettings.from_protocol(protocol)
    scenarios_file = Path(scenarios_path or DEFAULT_SCENARIOS_PATH)
    scenario_set = load_scenarios(scenarios_file)
    policy = load_policy(policy_dir or DEFAULT_POLICY_DIR)
    for what, made_with, used in (
        ("policy", scenario_set.policy_hash, policy.content_hash),
        ("protocol", scenario_set.protocol_hash, protocol.content_hash),
    ):
        if made_with != used:
            log.warning(
                "%s was generated with another %s (%s) than this server uses (%s): "
                "its expected ground truth may differ from the live one",
                scenarios_file,
                what,
                made_with,
                used,
            )
    return StudyInputs(
        study=study,
        protocol=protocol,
        settings=settings,
        scenario_set=scenario_set,
        scenario_hash=file_hash(scenarios_file),
        explainer=Explainer(policy.actor, settings),
        policy_hash=policy.content_hash,
        study_seed=scenario_set.seed if study_seed is None else study_seed,
    )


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
        }
        recorder = SessionRecorder.open(data_dir, inputs.study, label, info=info, resume=resume)
        clock = recorder.now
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


def note_start(
    runtime: SessionRuntime, participant_source: str, *, by: str, resumed: bool
) -> None:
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
    data_dir: str | Path | None = DEFAULT_DATA_DIR,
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
) -> StudyServer:
    """Open one session per participant, start listening, return the running server.

    ``port=0`` binds any free port (read ``server.port``); ``token=None``
    generates a pairing token (read ``server.token``). ``data_dir=None``
    records nothing; ``ssl_context`` (``study.server.certificate``) serves
    HTTPS and WSS. Raises a :class:`~study.errors.StudyError` (e.g. the
    recorder's ``ParticipantExistsError``) before binding if a session
    cannot be opened.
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
    hub = SessionHub(study)
    numbers = [parse_participant(p) for p in participants]
    if len(set(numbers)) != len(numbers):
        raise ServeError(f"participants {numbers} repeat a number; each needs its own session")
    runtimes = [
        open_runtime(inputs, p, hub, data_dir=data_dir, resume=resume, on_finish=on_finish)
        for p in numbers
    ]
    config = ServerConfig(
        token or new_token(), host, port, heartbeat_s, timeout_s, ssl_context=ssl_context
    )
    server = StudyServer(runtimes, hub, config, protocol=inputs.protocol)
    await server.start()
    return server


async def start_lobby_server(
    inputs: StudyInputs,
    *,
    data_dir: str | Path = DEFAULT_DATA_DIR,
    ledger_path: Callable[[str], Path] | None = None,
    ledger_dir: Path | None = None,
    host: str = "127.0.0.1",
    port: int = 0,
    token: str | None = None,
    heartbeat_s: float = 1.0,
    timeout_s: float = 10.0,
    ssl_context: ssl.SSLContext | None = None,
) -> StudyServer:
    """Listen with no session: the experimenter chooses and starts one in the console.

    ``inputs.study`` is the study the console proposes first (any other may be
    typed in); see :mod:`study.server.lobby`. Headsets that connect before a
    session starts are refused with ``not_started`` and connect again.
    """
    from study.server.lobby import SessionLobby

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
    server = StudyServer([], hub, config, protocol=inputs.protocol, sessions_from_console=True)
    lobby.server = server
    hub.lobby = lobby
    await server.start()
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
