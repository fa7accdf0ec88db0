"""What the consoles know: the hub's events folded per participant, sans I/O.

:class:`ConsoleView` is the one subscriber of the session hub on the console
side. :meth:`ConsoleView.apply` folds an event into the participant's
:class:`ParticipantHistory` (so a console that connects late gets the session
so far: rankings, questionnaire answers, forms, the log, the current trial and
its path) and returns the event as sent to the page.
:meth:`ConsoleView.snapshot` merges that history with ``hub.snapshot()``
(the server's own view of each session: phase, connection, block order).

Histories are mutable accumulators: a session of 48 trials folds about
1,500 events (30 steps each) and copying immutable state for each would cost
more than the whole console.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from study.console.messages import console_event
from study.server.controls import control_vocabulary
from study.server.plan import trial_id

MAX_LOG_ENTRIES = 20_000
"""Log entries kept per participant for late consoles: a guard against a flood only. A whole
session logs about 150 (every control, error, connection, ranking and phase milestone), and the
server counts a flood of rejected frames instead of logging each one."""

LOGGED_KINDS = frozenset({"log", "control", "connection", "rejected", "ranking"})
"""Kinds kept in the log (and the phase milestones of :data:`MILESTONE_PHASES`)."""

MILESTONE_PHASES = frozenset(
    {"consent", "demographics", "instructions", "questionnaire", "freeform", "done", "aborted"}
)
"""Phases logged when entered; trials are logged by their start of block and their ranking."""


@dataclass
class SessionPace:
    """How far the session is and how fast it goes: what the trial counter and expected end use.

    Times are the session clock (the events' ``t``). Only what this server run saw is
    timed: after a resume the mean starts again from the first trial shown since.
    """

    began_t: float | None = None
    """When demographics began (the participant's session, after consent)."""
    current: str | None = None
    """The trial shown last."""
    first_shown_t: float | None = None
    ended: dict[str, float] = field(default_factory=dict)
    """Trial id -> when its last attempt ended (ranked or skipped)."""

    def estimate(
        self, positions: Mapping[str, int], total: int | None, now_t: float | None
    ) -> dict[str, Any]:
        """Trial x of N, trials done, mean time per trial and the expected end (session clock).

        The mean is the time from the first trial shown to the last trial ended over the
        trials ended in between (questionnaires and pauses included); the expected end is
        the last trial's end plus that mean for each trial not yet done.
        """
        position = positions.get(self.current) if self.current is not None else None
        if position is None:
            done = 0
        elif self.current in self.ended:
            done = position
        else:
            done = position - 1
        last_end = max(self.ended.values(), default=None)
        mean = None
        if self.ended and self.first_shown_t is not None and last_end is not None:
            mean = (last_end - self.first_shown_t) / len(self.ended)
        expected_end = None
        if mean is not None and total is not None and last_end is not None:
            expected_end = last_end + max(total - done, 0) * mean
        return {
            "trial": position,
            "trial_id": self.current,
            "trials_total": total,
            "trials_done": done,
            "mean_trial_s": mean,
            "elapsed_s": self._elapsed(now_t),
            "expected_end_t": expected_end,
        }

    def _elapsed(self, now_t: float | None) -> float | None:
        """Since demographics began; for a session resumed later, its whole session clock."""
        if now_t is None or (self.began_t is None and self.current is None):
            return None
        return now_t - (self.began_t if self.began_t is not None else 0.0)


def trial_positions(session: Mapping[str, Any]) -> dict[str, int]:
    """Every trial id's place in the session (1-based, training first), from the plan outline."""
    training = session.get("training") or []
    positions = {trial_id("training", 0, i, i): i for i in range(1, len(training) + 1)}
    place = len(training)
    for block in session.get("order") or []:
        for in_block in range(1, len(block.get("scenarios") or ()) + 1):
            place += 1
            positions[trial_id("study", int(block["block"]), in_block, place)] = place
    return positions


@dataclass
class ParticipantHistory:
    """Everything the consoles have been told about one participant's session."""

    session: dict[str, Any] = field(default_factory=dict)
    headset: dict[str, Any] = field(default_factory=lambda: {"connected": False})
    phase: dict[str, Any] | None = None
    trial: dict[str, Any] | None = None
    path: list[dict[str, float]] = field(default_factory=list)
    step: dict[str, Any] | None = None
    rankings: list[dict[str, Any]] = field(default_factory=list)
    questionnaire: list[dict[str, Any]] = field(default_factory=list)
    forms: dict[str, Any] = field(default_factory=dict)
    log: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=MAX_LOG_ENTRIES))
    started_t: float | None = None
    last_t: float | None = None
    block_times: dict[int, dict[str, Any]] = field(default_factory=dict)
    """Per study block: session-clock time of its first and last phase event, its condition."""
    last_received_at: float | None = None
    pace: SessionPace = field(default_factory=SessionPace)
    _positions: dict[str, int] = field(default_factory=dict)
    _milestone: tuple[Any, ...] | None = None

    def apply(self, event: Mapping[str, Any]) -> bool:
        """Fold one prepared event in (see :meth:`ConsoleView.apply`); True if it was logged."""
        kind = event.get("kind")
        t = event.get("t")
        if isinstance(t, int | float):
            self.started_t = float(t) if self.started_t is None else self.started_t
            self.last_t = float(t)
            if isinstance(event.get("received_at"), int | float):
                self.last_received_at = float(event["received_at"])
        self._time(event)
        if kind == "session":
            self.session.update(event)
            self._positions = trial_positions(self.session)
        elif kind == "connection":
            self.headset.update({k: v for k, v in event.items() if k != "kind"})
        elif kind == "heartbeat":
            self.headset.update(connected=True, last_heartbeat=event.get("received_at"))
            if "latency_ms" in event:
                self.headset["latency_ms"] = event["latency_ms"]
        elif kind == "phase":
            block = event.get("block")
            if isinstance(block, int) and block > 0 and isinstance(t, int | float):
                times = self.block_times.setdefault(
                    block, {"start": t, "end": t, "condition": event.get("condition")}
                )
                times["end"] = t
            if event.get("phase") == "paused":
                # Keep what was paused; the page shows it under a PAUSED banner.
                before = self.phase or {}
                self.phase = {**before, **event, "phase": before.get("phase", "paused")}
                self.phase["paused"] = True
            else:
                self.phase = dict(event)
        elif kind == "trial":
            if _attempt_key(event) != _attempt_key(self.trial):
                self.path, self.step = [], None
            self.trial = dict(event)
        elif kind == "step":
            if self.trial is not None and _attempt_key(event) not in (
                _attempt_key(self.trial),
                (None, None),
            ):
                return False  # a late step of an attempt already replaced
            self.step = dict(event)
            if isinstance(event.get("pose"), Mapping):
                self.path.append(dict(event["pose"]))
        elif kind == "ranking":
            self.rankings.append(dict(event))
        elif kind == "questionnaire":
            self.questionnaire.append(dict(event))
        elif kind == "form":
            self.forms[str(event.get("form"))] = event.get("answers")
        if kind in LOGGED_KINDS or self._is_milestone(event):
            self.log.append(dict(event))
            return True
        return False

    def _time(self, event: Mapping[str, Any]) -> None:
        """Fold what the trial counter and the expected end need (:class:`SessionPace`)."""
        t, kind, pace = event.get("t"), event.get("kind"), self.pace
        if not isinstance(t, int | float):
            return
        trial = event.get("trial_id")
        if kind == "phase" and event.get("phase") == "demographics" and pace.began_t is None:
            pace.began_t = float(t)
        elif kind == "phase" and isinstance(trial, str) and event.get("phase") != "paused":
            if trial != pace.current:
                pace.current = trial
                pace.first_shown_t = float(t) if pace.first_shown_t is None else pace.first_shown_t
        elif isinstance(trial, str) and (
            kind == "ranking"
            or (kind == "control" and event.get("ok") and event.get("action") == "skip")
        ):
            pace.ended[trial] = float(t)

    def _is_milestone(self, event: Mapping[str, Any]) -> bool:
        """A phase worth a log line: a form, a questionnaire, the first trial of a block."""
        if event.get("kind") != "phase":
            return False
        phase, trial = event.get("phase"), event.get("trial_id")
        if phase in MILESTONE_PHASES:
            key: tuple[Any, ...] = (phase, event.get("block"))
        elif isinstance(trial, str) and phase != "paused":
            key = ("block", event.get("block"))  # training is block 0
        else:
            return False
        if key == self._milestone:
            return False  # the same block or phase again (its next trial, a resume)
        self._milestone = key
        return True

    def progress(self) -> dict[str, Any]:
        """:meth:`SessionPace.estimate` now, with the session's times as Unix seconds."""
        order = self.session.get("order") or []
        total = len(self.session.get("training") or []) + sum(
            len(b.get("scenarios") or ()) for b in order
        )
        estimate = self.pace.estimate(self._positions, total or None, self.last_t)
        offset = (
            self.last_received_at - self.last_t
            if self.last_received_at is not None and self.last_t is not None
            else None
        )
        end = estimate.pop("expected_end_t")
        estimate["expected_end_at"] = None if end is None or offset is None else end + offset
        estimate["at"] = self.last_received_at
        return estimate

    def snapshot(self) -> dict[str, Any]:
        return {
            "session": dict(self.session),
            "headset": dict(self.headset),
            "phase": self.phase,
            "trial": self.trial,
            "path": list(self.path),
            "step": self.step,
            "rankings": list(self.rankings),
            "questionnaire": list(self.questionnaire),
            "forms": dict(self.forms),
            "log": list(self.log),
            "started_t": self.started_t,
            "last_t": self.last_t,
            "block_times": [{"block": b, **times} for b, times in sorted(self.block_times.items())],
            "progress": self.progress(),
        }


PROGRESS_KINDS = frozenset({"session", "phase", "ranking", "control"})
"""Events that carry the participant's :meth:`ParticipantHistory.progress` to the page."""


def _with_trial_identity(ranking: dict[str, Any], trial: Mapping[str, Any] | None) -> None:
    """Give a ranking its trial's condition and block (the server's ranking names only the id),
    so a console opened later still counts it for the right condition."""
    if trial is None or ranking.get("trial_id") != trial.get("trial_id"):
        return
    condition = trial.get("condition")
    name = condition.get("name") if isinstance(condition, Mapping) else condition
    ranking.setdefault("condition", name)
    for key in ("block", "trial_in_block", "phase"):
        if key in trial:
            ranking.setdefault(key, trial[key])


def _attempt_key(event: Mapping[str, Any] | None) -> tuple[Any, Any]:
    if event is None:
        return (None, None)
    return (event.get("trial_id"), event.get("attempt"))


@dataclass
class ConsoleView:
    """Every participant's history, keyed by the events' ``participant`` (``None``: unnamed)."""

    histories: dict[str | None, ParticipantHistory] = field(default_factory=dict)

    def apply(self, event: Mapping[str, Any], received_at: float) -> dict[str, Any]:
        """Fold ``event`` into its participant's history; return it as sent to the page.

        ``received_at`` (Unix seconds) stamps every event: the hub's ``t`` is the
        session clock, which a browser cannot show as a time of day.
        """
        prepared = console_event(event)
        prepared["received_at"] = received_at
        participant = prepared.get("participant")
        if prepared.get("kind") == "lobby":
            # A new session of a number used before (after an abort): its history starts anew.
            self.histories.pop(prepared.get("started"), None)
        history = self.histories.setdefault(participant, ParticipantHistory())
        if prepared.get("kind") == "ranking":
            _with_trial_identity(prepared, history.trial)
        if history.apply(prepared):
            prepared["logged"] = True  # the page logs exactly what a late console's snapshot has
        if prepared.get("kind") in PROGRESS_KINDS:
            prepared["progress"] = history.progress()
        return prepared

    def participants(self, hub_snapshot: Mapping[str, Any]) -> list[str]:
        """Participants the hub serves, then any others events named, in first-seen order."""
        named = [s.get("participant") for s in hub_snapshot.get("sessions", ())]
        seen = [p for p in self.histories if p is not None]
        return list(dict.fromkeys(p for p in (*named, *seen) if p is not None))

    def choose(self, requested: str | None, hub_snapshot: Mapping[str, Any]) -> str | None:
        """The participant a console follows: the one asked for, else :func:`live_participant`."""
        if requested:
            return requested
        return live_participant(hub_snapshot) or next(iter(self.participants(hub_snapshot)), None)

    def snapshot(self, participant: str | None, hub_snapshot: Mapping[str, Any]) -> dict[str, Any]:
        """The first frame for a console following ``participant``."""
        history = self.histories.get(participant) or self.histories.get(None)
        snapshot = (history or ParticipantHistory()).snapshot()
        server_session = next(
            (s for s in hub_snapshot.get("sessions", ()) if s.get("participant") == participant),
            None,
        )
        if server_session is not None:
            _merge_server_session(snapshot, server_session, hub_snapshot)
        snapshot.update(
            kind="snapshot",
            participant=participant,
            participants=self.participants(hub_snapshot),
            server=hub_snapshot.get("server"),
            controls=control_vocabulary(),
        )
        if hub_snapshot.get("lobby") is not None:
            snapshot["lobby"] = hub_snapshot["lobby"]
        return snapshot


def live_participant(hub_snapshot: Mapping[str, Any]) -> str | None:
    """The session a console without ``?participant=`` follows: the first one still running,
    else the one started last (a lab day runs P001, then P002, ...: the bare URL shows the
    current one, never the day's first); None when the server runs no session."""
    sessions = [s for s in hub_snapshot.get("sessions", ()) if s.get("participant")]
    running = [s for s in sessions if not s.get("finished")]
    chosen = running[0] if running else sessions[-1] if sessions else None
    return None if chosen is None else str(chosen["participant"])


def _merge_server_session(
    snapshot: dict[str, Any], server: Mapping[str, Any], hub_snapshot: Mapping[str, Any]
) -> None:
    """Fill what the history lacks from the server's description of the session."""
    session = snapshot["session"]
    session.setdefault("study", hub_snapshot.get("study"))
    server_info = hub_snapshot.get("server") or {}
    if server_info.get("pairing_token"):
        session.setdefault("pairing_token", server_info["pairing_token"])
    session.setdefault("participant", server.get("participant"))
    for key in (
        "session_id",
        "data_path",
        "training",
        "pairing_token",
        "participant_source",
        "takeover_request",
    ):
        if server.get(key) is not None:
            session.setdefault(key, server[key])
    if "block_order" in server:  # the plan outline's order, when no session event was folded
        session.setdefault(
            "order",
            [{"block": i + 1, "condition": c} for i, c in enumerate(server["block_order"])],
        )
    # The server's own view is current; the history may still lag by the events in flight.
    snapshot["headset"].update(
        connected=bool(server.get("connected")),
        device_id=server.get("device_id") or snapshot["headset"].get("device_id"),
    )
    if server.get("step_ms") is not None:
        snapshot["headset"]["step_ms"] = server["step_ms"]
    phase = {k: server[k] for k in _PHASE_KEYS if server.get(k) is not None}
    if phase.get("phase") == "paused" and server.get("paused_from"):
        phase = {**phase, "phase": server["paused_from"], "paused": True}
    if phase and snapshot["phase"] is None:
        snapshot["phase"] = phase
    if server.get("finished"):
        snapshot["finished"] = server["finished"]


_PHASE_KEYS = ("phase", "item", "trial_id", "attempt", "block", "condition", "scenario_id")
