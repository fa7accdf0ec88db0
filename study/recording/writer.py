"""The session recorder: durable, append-only, idempotent writing of one participant's data.

Layout of ``data/raw/<study>/<participant>/`` (docs/data-format.md, docs/recording.md)::

    session.json                    identity, hashes, order, seeds, versions, times
    events.jsonl                    append-only log, every line fsynced
    events/part-000000-000041.parquet   the log as parquet, one part per checkpoint
    trials/part-2-study-007-a01.parquet one part per trial attempt
    steps/part-2-study-007-a01.parquet  that attempt's policy steps
    questionnaire/part-block-1.parquet  one part per block
    demographics.parquet, freeform.parquet

Every part is written by :func:`~study.recording.durable.write_atomic` before
the call that records it returns, so a crash loses at most the trial in
progress. A part's name is its record's key, so a record whose key is already
on disk is not written again, and nothing is ever overwritten.

>>> import tempfile
>>> root = tempfile.mkdtemp()
>>> recorder = SessionRecorder.open(root, "demo", "P001", info=example_info())
>>> recorder.log_event("headset", "hello", {"device": "sim"}, key="headset:0")
1
>>> recorder.log_event("headset", "hello", {"device": "sim"}, key="headset:0") is None
True
>>> recorder.close()
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import platform
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from study.forms import demographics_problem, freeform_problem, questionnaire_problem
from study.protocol import DemographicField, FreeformQuestion, Questionnaire
from study.recording.durable import (
    AppendLog,
    fsync_dir,
    json_safe,
    make_dirs_durable,
    read_json_lines,
    write_atomic,
)
from study.recording.errors import (
    NothingToResumeError,
    ParticipantExistsError,
    RecordingError,
    RecordValidationError,
)
from study.recording.reader import read_table
from study.recording.schema import (
    BLOCK_KEYS,
    EVENT_SOURCES,
    IDENTITY,
    PHASES,
    SCHEMA_VERSION,
    SESSION_FILE,
    TABLES,
    TRIAL_KEYS,
    TRIAL_STATUSES,
    SchemaError,
    build_table,
    participant_dir,
    read_session,
)

EVENTS_LOG = "events.jsonl"
INFO_KEYS = ("protocol_hash", "policy_hash", "scenario_set_hash", "block_order", "seeds")
"""What the caller of :meth:`SessionRecorder.open` states about a new session."""
EVENT_SYNC_INTERVAL_S = 0.25
"""Longest time a logged event waits for its fsync (see :meth:`SessionRecorder.log_event`)."""
FINAL_TRIAL_STATUSES = frozenset({"completed", "skipped"})
"""Statuses after which a trial is not presented again."""

_IDENTITY_NAMES = tuple(c.name for c in IDENTITY)
_TRIAL_KEY_NAMES = tuple(c.name for c in TRIAL_KEYS if c.name not in _IDENTITY_NAMES)
_BEGIN_NAMES = (*_TRIAL_KEY_NAMES, "scenario_set", "object_ids")
_BLOCK_KEY_NAMES = tuple(c.name for c in BLOCK_KEYS if c.name not in _IDENTITY_NAMES)


@dataclass(frozen=True)
class TrialKey:
    """One trial attempt: (phase, trial_index, attempt) within a participant."""

    phase: str
    trial_index: int
    attempt: int

    @classmethod
    def of(cls, row: Mapping[str, Any]) -> TrialKey:
        return cls(str(row["phase"]), int(row["trial_index"]), int(row["attempt"]))

    @property
    def part_name(self) -> str:
        """Part file name; sorts training before study, then by trial and attempt."""
        order = PHASES.index(self.phase) + 1
        return f"part-{order}-{self.phase}-{self.trial_index:03d}-a{self.attempt:02d}.parquet"


@dataclass(frozen=True)
class ResumePoint:
    """What a resumed participant folder already holds.

    ``interrupted`` is the attempt that was in progress when the session
    stopped; it is now recorded as ``aborted`` and the session presents the
    trial again as attempt ``interrupted["attempt"] + 1``.
    """

    trials: tuple[dict[str, Any], ...]
    interrupted: dict[str, Any] | None
    questionnaire_blocks: frozenset[int]
    demographics_done: bool
    freeform_done: bool
    consent_confirmed: bool
    """Whether the event log holds the experimenter's consent confirmation."""

    @property
    def last_trial(self) -> dict[str, Any] | None:
        """The last recorded trial attempt in session order (None before the first)."""
        return self.trials[-1] if self.trials else None

    def is_done(self, phase: str, trial_index: int) -> bool:
        """Whether the trial has a completed or skipped attempt (so it is not presented again)."""
        return any(
            t["phase"] == phase
            and t["trial_index"] == trial_index
            and t["status"] in FINAL_TRIAL_STATUSES
            for t in self.trials
        )

    def next_attempt(self, phase: str, trial_index: int) -> int:
        """The attempt number the trial gets when presented next."""
        attempts = [
            int(t["attempt"])
            for t in self.trials
            if t["phase"] == phase and t["trial_index"] == trial_index
        ]
        return max(attempts, default=0) + 1


TRIAL_TIMES = ("t_shown", "t_start", "t_drive_end")
"""Times of an attempt logged as they happen, so an attempt cut short keeps them."""


@dataclass
class _OpenTrial:
    keys: dict[str, Any]
    steps: list[dict[str, Any]] = field(default_factory=list)
    times: dict[str, float] = field(default_factory=dict)


def now_iso() -> str:
    """The wall clock in ISO 8601 UTC with a ``Z``."""
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def software_versions() -> dict[str, str]:
    """Versions of the software that shapes recorded data."""
    versions = {"python": platform.python_version()}
    for distribution, name in (
        ("immersive-xai-study", "xvr"),
        ("numpy", "numpy"),
        ("pyarrow", "pyarrow"),
        ("torch", "torch"),
        ("aiohttp", "aiohttp"),
    ):
        try:
            versions[name] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            continue
    return versions


def example_info() -> dict[str, Any]:
    """A session description for examples and tests (hashes are placeholders)."""
    return {
        "protocol_hash": "sha256:protocol",
        "policy_hash": "sha256:policy",
        "scenario_set_hash": "sha256:scenarios",
        "block_order": ["None", "XAI", "Lidar", "XAI+Lidar"],
        "seeds": {"study_seed": 2024, "trial_order_seed": 1},
    }


class SessionRecorder:
    """Records one participant's session into its folder; see the module docstring.

    Open with :meth:`open`. The session clock (:meth:`now`) runs from the
    session's start and continues across a resume, so ``t`` columns of a
    resumed session stay comparable.
    """

    def __init__(self, folder: Path, session: dict[str, Any], resume_point: ResumePoint | None):
        self.folder = folder
        self.session = session
        self.study: str = session["study"]
        self.participant: str = session["participant"]
        self.resume_point = resume_point
        self._identity = {"study": self.study, "participant": self.participant}
        started = dt.datetime.fromisoformat(session["started_at"].replace("Z", "+00:00"))
        self._clock_origin = time.monotonic() - (dt.datetime.now(dt.UTC) - started).total_seconds()
        records = list(read_json_lines(folder / EVENTS_LOG))
        self._next_seq = max((int(r["seq"]) for r in records), default=-1) + 1
        self._event_keys = {r["key"] for r in records if r.get("key") is not None}
        self._consent_in_log_at_open = any(_is_consent(r) for r in records)
        self._begun_in_log_at_open = _last_unrecorded_begin(records)
        self._flushed_seq = _flushed_event_seq(folder)
        self._pending_events = [r for r in records if int(r["seq"]) > self._flushed_seq]
        self._log = AppendLog(folder / EVENTS_LOG)
        self._last_sync = time.monotonic()
        self._open_trial: _OpenTrial | None = None
        self._closed = False

    # -- opening ---------------------------------------------------------------------------

    @classmethod
    def open(
        cls,
        root: str | Path,
        study: str,
        participant: str,
        *,
        info: Mapping[str, Any] | None = None,
        resume: bool = False,
    ) -> SessionRecorder:
        """Start a participant's session, or with ``resume=True`` continue a recorded one.

        A new session needs ``info`` with :data:`INFO_KEYS` (``software`` is
        filled in if absent). Starting a participant whose folder already
        holds data raises :class:`ParticipantExistsError`. On resume, ``info``
        (if given) must name the same protocol, policy, scenario set, order and
        seeds as the recorded session; :attr:`resume_point` tells what is done.
        """
        try:
            folder = participant_dir(root, study, participant)
        except SchemaError as exc:
            raise RecordingError(str(exc)) from exc
        warm_up()
        if resume:
            return cls._resume(folder, info)
        if folder.exists() and any(folder.iterdir()):
            raise ParticipantExistsError(folder, _exists_message(folder))
        if info is None:
            raise RecordingError(f"a new session needs its description: {list(INFO_KEYS)}")
        missing = [k for k in INFO_KEYS if k not in info]
        if missing:
            raise RecordingError(f"the session description lacks {missing}")
        session: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION,
            "study": study,
            "participant": participant,
            **{k: info[k] for k in INFO_KEYS},
            "software": dict(info.get("software") or software_versions()),
            "started_at": now_iso(),
            "ended_at": None,
            "status": "in_progress",
            "resumed_at": [],
        }
        extra = {k: v for k, v in info.items() if k not in session and k != "software"}
        session.update(extra)
        make_dirs_durable(folder)
        for name in ("trials", "steps", "questionnaire", "events"):
            (folder / name).mkdir(exist_ok=True)
        fsync_dir(folder)
        _write_session(folder, session)
        recorder = cls(folder, session, None)
        recorder.log_event("recorder", "session_started", {"participant": participant})
        return recorder

    @classmethod
    def _resume(cls, folder: Path, info: Mapping[str, Any] | None) -> SessionRecorder:
        if not (folder / SESSION_FILE).is_file():
            raise NothingToResumeError(
                f"{folder} holds no recorded session to resume; start it without --resume"
            )
        try:
            session = read_session(folder)
        except SchemaError as exc:
            raise RecordingError(f"cannot resume: {exc}") from exc
        if session["status"] == "completed":
            raise RecordingError(
                f"{folder}: the session of {session['participant']} is already completed; "
                "there is nothing to resume"
            )
        if info is not None:
            changed = [k for k in INFO_KEYS if k in info and info[k] != session[k]]
            if changed:
                raise RecordingError(
                    f"{folder}: cannot resume with a different {', '.join(changed)} than the "
                    "recorded session; resume with the files it was started with"
                )
        session["status"] = "in_progress"
        session["ended_at"] = None
        session.setdefault("resumed_at", []).append(now_iso())
        _write_session(folder, session)
        recorder = cls(folder, session, None)
        interrupted = recorder._abort_interrupted_trial()
        trials = read_table(folder, "trials").to_pylist()
        questionnaire = read_table(folder, "questionnaire").column("block").to_pylist()
        recorder.resume_point = ResumePoint(
            trials=tuple(sorted(trials, key=lambda t: TrialKey.of(t).part_name)),
            interrupted=interrupted,
            questionnaire_blocks=frozenset(int(b) for b in questionnaire),
            demographics_done=(folder / "demographics.parquet").is_file(),
            freeform_done=(folder / "freeform.parquet").is_file(),
            consent_confirmed=recorder._consent_in_log_at_open,
        )
        recorder.log_event(
            "recorder",
            "session_resumed",
            {
                "recorded_trials": len(trials),
                "interrupted": None if interrupted is None else _key_dict(interrupted),
            },
        )
        return recorder

    def _abort_interrupted_trial(self) -> dict[str, Any] | None:
        """Record the attempt begun but never ended (a crash) as aborted; return its row."""
        begun = self._begun_in_log_at_open
        if begun is None or self._trial_on_disk(TrialKey.of(begun)):
            return None
        row = {**begun, "status": "aborted", "revisions": 0}
        self.record_trial(row, ())
        return {**self._identity, **row}

    # -- the session clock and the event log -----------------------------------------------

    def now(self) -> float:
        """Seconds on the session clock (0 = session start, continued across resumes)."""
        return time.monotonic() - self._clock_origin

    def log_event(
        self,
        source: str,
        kind: str,
        payload: Mapping[str, Any],
        *,
        key: str | None = None,
        t: float | None = None,
        durable: bool | None = None,
    ) -> int | None:
        """Append an event to the log and return its ``seq``; None if ``key`` was logged before.

        ``key`` identifies a client event (e.g. ``"headset:<seq>"``) so that a
        resend after a reconnect is logged once. The line is fsynced when
        ``durable`` is true; by default (None) lines are group-committed: fsynced
        when :data:`EVENT_SYNC_INTERVAL_S` has passed since the last fsync, and
        always with the next trial, questionnaire or form record. The log
        becomes parquet parts of the events table at each questionnaire and
        form, and at the end (:meth:`flush_events`). So states
        streamed at 10 Hz by 24 headsets do not cost an fsync each, and a crash
        loses at most that interval of events, all of the trial in progress.
        """
        self._check_open()
        if source not in EVENT_SOURCES:
            raise RecordValidationError(f"event source {source!r} is not one of {EVENT_SOURCES}")
        if key is not None and key in self._event_keys:
            return None
        seq = self._next_seq
        record = {
            "seq": seq,
            "t": self.now() if t is None else float(t),
            "wall_time": now_iso(),
            "source": source,
            "kind": kind,
            "payload": json_safe(dict(payload)),
        }
        if key is not None:
            record["key"] = key
        now = time.monotonic()
        sync = durable if durable is not None else now - self._last_sync >= EVENT_SYNC_INTERVAL_S
        self._log.append(record, sync=sync)  # whole or not at all: a failed line can be retried
        if key is not None:
            self._event_keys.add(key)
        if sync:
            self._last_sync = now
        self._next_seq += 1
        self._pending_events.append(record)
        return seq

    def flush_events(self) -> None:
        """Write the events logged since the last flush as one parquet part."""
        if not self._pending_events:
            return
        self._log.sync()
        self._last_sync = time.monotonic()
        records = self._pending_events
        first, last = int(records[0]["seq"]), int(records[-1]["seq"])
        columns = {
            **{name: [value] * len(records) for name, value in self._identity.items()},
            "seq": [int(r["seq"]) for r in records],
            "t": [float(r["t"]) for r in records],
            "wall_time": [
                dt.datetime.fromisoformat(r["wall_time"].replace("Z", "+00:00")) for r in records
            ],
            "source": [r["source"] for r in records],
            "kind": [r["kind"] for r in records],
            "payload": [json.dumps(r["payload"], separators=(",", ":")) for r in records],
        }
        table = build_table("events", columns)
        _write_part(self.folder / "events" / f"part-{first:06d}-{last:06d}.parquet", table)
        self._flushed_seq = last
        self._pending_events = []

    # -- trials ----------------------------------------------------------------------------

    def begin_trial(self, keys: Mapping[str, Any], *, t: float | None = None) -> bool:
        """Mark an attempt as in progress (shown at ``t``, default now); False if it is
        already recorded (a resend).

        ``keys``: the trial keys (phase, block, trial_in_block, trial_index,
        attempt, condition, xai, lidar, scenario_id) plus scenario_set and
        object_ids. They are logged (the line's ``t`` is ``t_shown``), so after a
        crash the attempt is recorded as aborted on resume, with its times.
        """
        self._check_open()
        if self._open_trial is not None:
            raise RecordingError(
                f"trial {TrialKey.of(self._open_trial.keys)} is still open; end it first"
            )
        begin = _only(keys, _BEGIN_NAMES, "trial keys")
        key = TrialKey.of(begin)
        t_shown = self.now() if t is None else float(t)
        opened = _OpenTrial(begin, times={"t_shown": t_shown})
        if self._trial_on_disk(key):
            self._open_trial = opened
            return False
        self.log_event("recorder", "trial_begin", begin, t=t_shown)
        self._open_trial = opened  # only once logged: a failed begin can be called again
        return True

    def mark_trial_time(self, name: str, t: float) -> None:
        """Log a time of the open attempt (``t_start``, ``t_drive_end``) as it happens.

        :meth:`end_trial` fills it in where the outcome leaves it null, and an
        attempt cut short by a crash is recorded with it on resume.
        """
        if self._open_trial is None:
            raise RecordingError("no trial is open; call begin_trial first")
        if name not in TRIAL_TIMES[1:]:
            raise RecordValidationError(f"trial time {name!r} is not one of {TRIAL_TIMES[1:]}")
        self._open_trial.times[name] = float(t)
        self.log_event("recorder", "trial_time", {"name": name}, t=t)

    def record_step(self, step: Mapping[str, Any]) -> None:
        """Add one policy step to the open attempt; :meth:`end_trial` writes it."""
        if self._open_trial is None:
            raise RecordingError("no trial is open; call begin_trial first")
        self._open_trial.steps.append(dict(step))

    def end_trial(
        self, outcome: Mapping[str, Any], *, steps: Sequence[Mapping[str, Any]] | None = None
    ) -> bool:
        """Record the open attempt with its outcome and steps; False if it was already recorded.

        ``outcome``: ``status`` and ``revisions`` and any of the trial table's
        nullable columns (ranking, importance, tau, t_*); ``response_time_s``
        defaults to ``t_confirmed - t_hold_end``. ``steps``, if given, are the
        attempt's steps (instead of those added by :meth:`record_step`). If the
        write fails (a full disk), the attempt stays open, so the same call can
        be made again once there is room.
        """
        if self._open_trial is None:
            raise RecordingError("no trial is open; call begin_trial first")
        trial = self._open_trial
        if steps is not None:
            trial.steps = [dict(step) for step in steps]
        row = {**trial.keys, **outcome}
        for name, value in trial.times.items():
            if row.get(name) is None:
                row[name] = value
        if row.get("response_time_s") is None and None not in (
            row.get("t_confirmed"),
            row.get("t_hold_end"),
        ):
            row["response_time_s"] = float(row["t_confirmed"]) - float(row["t_hold_end"])
        recorded = self.record_trial(row, trial.steps)
        self._open_trial = None
        return recorded

    def record_trial(
        self, trial: Mapping[str, Any], steps: Sequence[Mapping[str, Any]] = ()
    ) -> bool:
        """Write one trial attempt and its steps durably; False if its key is already on disk.

        The steps part is written first and the trial part last, so a trial
        part on disk means the attempt is complete. Steps carry only their own
        columns; the trial keys are filled in from ``trial``.
        """
        self._check_open()
        row = {**self._identity, **trial}
        _check_choice(row, "status", TRIAL_STATUSES)
        _check_choice(row, "phase", PHASES)
        key = TrialKey.of(row)
        if self._trial_on_disk(key):
            return False
        keys = {name: row[name] for name in (*_IDENTITY_NAMES, *_TRIAL_KEY_NAMES)}
        trial_table = self._build("trials", [row])
        steps_table = self._build("steps", [{**keys, **s} for s in steps]) if steps else None
        if steps_table is not None:
            _write_part(self.folder / "steps" / key.part_name, steps_table)
        _write_part(self.folder / "trials" / key.part_name, trial_table)
        self.log_event(
            "recorder", "trial_recorded", {**_key_dict(row), "status": row["status"]}, durable=True
        )
        return True

    def _trial_on_disk(self, key: TrialKey) -> bool:
        return (self.folder / "trials" / key.part_name).is_file()

    # -- questionnaires and forms ----------------------------------------------------------

    def record_questionnaire(
        self,
        block: Mapping[str, Any],
        answers: Mapping[str, int],
        questionnaire: Questionnaire,
        *,
        t: float | None = None,
    ) -> bool:
        """Write a block's questionnaire (raw answers, reverse-coded flags, scores) durably.

        ``block``: block, condition, xai, lidar. False if the block's
        questionnaire is already on disk.
        """
        self._check_open()
        keys = _only(block, _BLOCK_KEY_NAMES, "block keys")
        path = self.folder / "questionnaire" / f"part-block-{int(keys['block'])}.parquet"
        if path.is_file():
            return False
        problem = questionnaire_problem(answers, questionnaire)
        if problem is not None:
            raise RecordValidationError(f"questionnaire of block {keys['block']}: {problem}")
        scale = questionnaire.scale
        rows = []
        for item in questionnaire.item_ids:
            answer = answers[item]
            reverse = item in questionnaire.reverse_coded
            rows.append(
                {
                    **self._identity,
                    **keys,
                    "item": item,
                    "answer": answer,
                    "reverse_coded": reverse,
                    "score": scale.reverse(answer) if reverse else answer,
                    "t": t,
                }
            )
        _write_part(path, self._build("questionnaire", rows))
        self.log_event("recorder", "questionnaire_recorded", {"block": int(keys["block"])})
        self.flush_events()
        return True

    def record_demographics(
        self, answers: Mapping[str, Any], fields: Sequence[DemographicField]
    ) -> bool:
        """Write the demographics form durably; False if it is already on disk."""
        self._check_open()
        path = self.folder / "demographics.parquet"
        if path.is_file():
            return False
        problem = demographics_problem(answers, fields)
        if problem is not None:
            raise RecordValidationError(f"demographics: {problem}")
        rows = []
        for f in fields:
            value = answers[f.id]
            number = float(value) if f.type == "integer" else None
            rows.append({**self._identity, "field": f.id, "value": str(value), "number": number})
        _write_part(path, self._build("demographics", rows))
        self.log_event("recorder", "demographics_recorded", {})
        self.flush_events()
        return True

    def record_freeform(
        self,
        answers: Mapping[str, str],
        questions: Sequence[FreeformQuestion],
        *,
        t: float | None = None,
    ) -> bool:
        """Write the freeform answers durably; False if they are already on disk."""
        self._check_open()
        path = self.folder / "freeform.parquet"
        if path.is_file():
            return False
        problem = freeform_problem(answers, questions)
        if problem is not None:
            raise RecordValidationError(f"freeform: {problem}")
        rows = [
            {**self._identity, "question": q.id, "text": q.text, "answer": answers[q.id], "t": t}
            for q in questions
        ]
        _write_part(path, self._build("freeform", rows))
        self.log_event("recorder", "freeform_recorded", {})
        self.flush_events()
        return True

    def note_headset(self, headset: Mapping[str, Any]) -> None:
        """Add a headset that ran the session to ``session.json``'s ``headsets`` (once each).

        ``headset`` holds ``device_id``, ``app_version``, ``protocol_version`` and ``client``
        (``{"mode", "user_agent"}`` of the hello, or null for an app before protocol 1.3).
        """
        self._check_open()
        entry = json_safe(dict(headset))
        known = self.session.setdefault("headsets", [])
        if entry not in known:
            known.append(entry)
            _write_session(self.folder, self.session)

    # -- closing ---------------------------------------------------------------------------

    def finish(self, status: str = "completed") -> None:
        """End the session: flush the log and record the end time and status in session.json."""
        self._check_open()
        if status not in ("completed", "aborted"):
            raise RecordingError(f"a session ends completed or aborted, not {status!r}")
        self.log_event("recorder", "session_finished", {"status": status})
        self.flush_events()
        self.session["status"] = status
        self.session["ended_at"] = now_iso()
        _write_session(self.folder, self.session)
        self.close()

    def close(self) -> None:
        """Flush and close without ending the session (it stays resumable)."""
        if self._closed:
            return
        self.flush_events()
        self._log.close()
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"the recorder of {self.participant} is closed")

    def _build(self, name: str, rows: Iterable[Mapping[str, Any]]) -> pa.Table:
        rows = list(rows)
        names = [c.name for c in TABLES[name]]
        for row in rows:
            unknown = sorted(set(row) - set(names))
            if unknown:
                raise RecordValidationError(f"table {name}: unknown columns {unknown}")
            for identity in _IDENTITY_NAMES:
                if row.get(identity, self._identity[identity]) != self._identity[identity]:
                    raise RecordValidationError(
                        f"table {name}: {identity} {row[identity]!r} is not this session's "
                        f"{self._identity[identity]!r}"
                    )
        nullable = {c.name for c in TABLES[name] if c.nullable}
        columns: dict[str, list[Any]] = {}
        for column in names:
            if column in self._identity:
                columns[column] = [self._identity[column]] * len(rows)
                continue
            absent = [i for i, row in enumerate(rows) if column not in row]
            if absent and column not in nullable:
                raise RecordValidationError(
                    f"table {name}: column {column!r} is missing (it cannot be null)"
                )
            columns[column] = [row.get(column) for row in rows]
        try:
            return build_table(name, columns)
        except (SchemaError, pa.ArrowException) as exc:
            raise RecordValidationError(f"table {name}: {_culprit(name, columns, exc)}") from exc


def _culprit(name: str, columns: Mapping[str, list[Any]], error: Exception) -> str:
    """The first column whose values do not convert to its Arrow type, with the reason."""
    for column in TABLES[name]:
        try:
            pa.array(columns[column.name], type=column.type)
        except (pa.ArrowException, TypeError, ValueError) as exc:
            return f"column {column.name!r} ({column.type}): {exc}"
    return str(error)


ABORTED_DIR = "aborted"
"""Where a study keeps the folders of aborted sessions whose number was given out again."""


def set_aside_aborted(folder: Path) -> Path | None:
    """Move an aborted session's folder to ``<study>/aborted/<id>-<n>``, losing nothing.

    The order ledger frees an aborted participant's number (its block order)
    for the next person; their session needs the folder name, so the aborted
    recording moves aside, whole, by one atomic rename. Returns the new place,
    or None when ``folder`` does not exist. A folder whose session is not
    ``aborted`` is left alone (the recorder then refuses to overwrite it).
    """
    if not folder.exists():
        return None
    try:
        status = read_session(folder)["status"]
    except SchemaError:
        return None
    if status != "aborted":
        return None
    retired = folder.parent / ABORTED_DIR
    make_dirs_durable(retired)
    attempt = 1
    while (retired / f"{folder.name}-{attempt}").exists():
        attempt += 1
    target = retired / f"{folder.name}-{attempt}"
    folder.rename(target)
    fsync_dir(folder.parent)
    fsync_dir(retired)
    return target


def _exists_message(folder: Path) -> str:
    status = "unknown status"
    with contextlib.suppress(SchemaError):
        status = read_session(folder)["status"]
    trials = len(list((folder / "trials").glob("*.parquet")))
    return (
        f"{folder} already holds a session ({status}, {trials} trial attempts recorded); "
        "recorded data is never overwritten: pass --resume to continue it, "
        "or choose another participant id"
    )


def _write_session(folder: Path, session: Mapping[str, Any]) -> None:
    text = json.dumps(session, indent=2, ensure_ascii=False) + "\n"
    write_atomic(folder / SESSION_FILE, text.encode("utf-8"))


@cache
def warm_up() -> None:
    """Pay the first parquet write's one-time cost now, before the session runs.

    pyarrow imports pandas on its first ``write_table``: seconds on a loaded
    machine, holding the interpreter lock, so a server that paid it at the
    first form of a session answered no heartbeat for that long
    (``benchmarks/bench_heartbeat.py``). :meth:`SessionRecorder.open` calls this.
    """
    table = build_table("demographics", {c.name: [] for c in TABLES["demographics"]})
    pq.write_table(table, pa.BufferOutputStream())


def _write_part(path: Path, table: pa.Table) -> None:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_atomic(path, sink.getvalue().to_pybytes())


def _last_unrecorded_begin(records: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The keys of the last ``trial_begin`` in the log that no ``trial_recorded`` follows,
    with the times logged for it (``t_shown`` from the begin, then ``trial_time`` lines)."""
    begun: dict[str, Any] | None = None
    for record in records:
        if record["source"] != "recorder":
            continue
        if record["kind"] == "trial_begin":
            begun = {**record["payload"], "t_shown": float(record["t"])}
        elif record["kind"] == "trial_time" and begun is not None:
            begun[str(record["payload"]["name"])] = float(record["t"])
        elif record["kind"] == "trial_recorded":
            begun = None
    return begun


def _is_consent(record: Mapping[str, Any]) -> bool:
    """Whether an event-log record is the experimenter's consent confirmation."""
    payload = record.get("payload")
    return (
        record.get("source") == "console"
        and record.get("kind") == "control"
        and isinstance(payload, Mapping)
        and payload.get("action") == "consent"
    )


def _flushed_event_seq(folder: Path) -> int:
    """The last seq already in a parquet part of the events table (-1 if none)."""
    lasts = [int(p.stem.rsplit("-", 1)[1]) for p in (folder / "events").glob("part-*.parquet")]
    return max(lasts, default=-1)


def _only(values: Mapping[str, Any], names: Sequence[str], what: str) -> dict[str, Any]:
    missing = [n for n in names if n not in values]
    unknown = sorted(set(values) - set(names))
    if missing or unknown:
        raise RecordValidationError(f"{what}: missing {missing}, unknown {unknown}")
    return {n: values[n] for n in names}


def _check_choice(row: Mapping[str, Any], column: str, choices: Sequence[str]) -> None:
    if row.get(column) not in choices:
        raise RecordValidationError(f"{column} {row.get(column)!r} is not one of {list(choices)}")


def _key_dict(row: Mapping[str, Any]) -> dict[str, Any]:
    return {"phase": row["phase"], "trial_index": row["trial_index"], "attempt": row["attempt"]}
