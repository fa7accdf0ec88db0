"""A resumed session's earlier server runs, rebuilt from its recording as console events.

After a restart of ``xvr serve`` the console side has seen nothing of a resumed session's
earlier runs. :func:`recorded_events` reads the participant folder and gives back the events
the hub published during those runs, in the hub's shapes (``protocols/schemas/console/``): the
phase milestones, every control (applied and refused), link and drop, refused frame, ranking
(with its ground truth from the ``trials`` table), questionnaire (answers from the
``questionnaire`` table) and form, the participant's presence and every attempt cut by their
absence, stamped with the time of day they were recorded. Each resume
adds a ``log`` line (``code: interrupted``) naming the attempt the stop cut short, which the
recording keeps as aborted and the session presents again. The page folds these exactly like
live events, so the console of a resumed session shows what a console that watched the whole
session would (docs/console.md, After a restart).

:func:`events_from_records` is the pure part: event-log records and table rows in, events out.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from study.recording.durable import read_json_lines
from study.recording.events import EVENTS_LOG
from study.recording.reader import read_table
from study.sansio.plan import trial_id
from study.sansio.session.presence import away_repeat_notice

RESUMED = ("recorder", "session_resumed")
"""The record a resume writes first: what follows it is this server run's, published live."""

_SAME_KIND = {
    ("server", "phase"): "phase",
    ("server", "connection"): "connection",
    ("server", "rejected"): "rejected",
    ("headset", "presence"): "presence",
}


def recorded_events(folder: Path, participant: str) -> list[dict[str, Any]]:
    """The console events of the runs before the last resume of ``folder``'s session.

    Empty when the session was never resumed (everything then comes live) or the folder
    holds no event log.
    """
    records = list(read_json_lines(folder / EVENTS_LOG))
    if not any((r.get("source"), r.get("kind")) == RESUMED for r in records):
        return []
    trials = read_table(folder, "trials").to_pylist()
    answers = read_table(folder, "questionnaire").to_pylist()
    return events_from_records(records, trials, answers, participant)


def events_from_records(
    records: Sequence[Mapping[str, Any]],
    trials: Iterable[Mapping[str, Any]],
    answers: Iterable[Mapping[str, Any]],
    participant: str,
) -> list[dict[str, Any]]:
    """The console events of ``records`` up to the last ``session_resumed`` (included)."""
    last = max(
        (i for i, r in enumerate(records) if (r.get("source"), r.get("kind")) == RESUMED),
        default=-1,
    )
    rows = list(trials)
    by_attempt = {(_trial_id(row), int(row["attempt"])): row for row in rows}
    by_key = {_key(row): row for row in rows}
    by_block: dict[int, dict[str, int]] = {}
    for row in answers:
        by_block.setdefault(int(row["block"]), {})[str(row["item"])] = int(row["answer"])
    events = []
    for record in records[: last + 1]:
        event = _event(record, by_attempt, by_key, by_block)
        if event is not None:
            events.append(
                {
                    **event,
                    "participant": participant,
                    "t": float(record["t"]),
                    "received_at": _unix(record.get("wall_time")),
                }
            )
    return events


def _event(
    record: Mapping[str, Any],
    trials: Mapping[tuple[str, int], Mapping[str, Any]],
    by_key: Mapping[tuple[str, int, int], Mapping[str, Any]],
    answers: Mapping[int, dict[str, int]],
) -> dict[str, Any] | None:
    source, kind = str(record.get("source")), str(record.get("kind"))
    payload = dict(record.get("payload") or {})
    if (source, kind) in _SAME_KIND:
        return {"kind": _SAME_KIND[source, kind], **payload}
    if (source, kind) == ("console", "control"):
        return {"kind": "control", "ok": True, **payload}
    if (source, kind) == ("console", "control_refused"):
        return {"kind": "control", "ok": False, **payload}
    if (source, kind) == ("server", "ranking"):
        return _ranking(payload, trials.get((str(payload["trial_id"]), int(payload["attempt"]))))
    if (source, kind) == ("recorder", "questionnaire_recorded"):
        block = int(payload["block"])
        return {"kind": "questionnaire", "block": block, "answers": answers.get(block, {})}
    if (source, kind) == ("recorder", "demographics_recorded"):
        return {"kind": "form", "form": "demographics"}
    if (source, kind) == ("recorder", "freeform_recorded"):
        return {"kind": "form", "form": "freeform"}
    if (source, kind) == ("server", "away_repeat"):
        return away_repeat_notice(payload)
    if (source, kind) == RESUMED:
        interrupted = payload.get("interrupted")
        return _resumed(None if interrupted is None else by_key.get(_key(interrupted)))
    return None


def _ranking(payload: dict[str, Any], trial: Mapping[str, Any] | None) -> dict[str, Any]:
    """The hub's ranking event: the recorded ranking with the trial's ground truth."""
    ranking = {"kind": "ranking", **payload}
    if trial is not None and trial.get("importance") is not None:
        ids = [str(i) for i in trial["object_ids"]]
        importance = [float(v) for v in trial["importance"]]
        ranking["importance"] = dict(zip(ids, importance, strict=True))
        # Most important first, ties in scenario order: as the server ranks it live.
        order = sorted(range(len(ids)), key=lambda i: -importance[i])
        ranking["ground_truth"] = [ids[i] for i in order]
    return ranking


def _resumed(interrupted: Mapping[str, Any] | None) -> dict[str, Any]:
    if interrupted is None:
        return {
            "kind": "log",
            "level": "warning",
            "code": "resumed",
            "message": "the server stopped and the session was resumed; no trial was cut short",
        }
    tid = _trial_id(interrupted)
    attempt = int(interrupted["attempt"])
    return {
        "kind": "log",
        "level": "warning",
        "code": "interrupted",
        "trial_id": tid,
        "attempt": attempt,
        "message": f"the server stopped during {tid} (attempt {attempt}); the session was "
        f"resumed, the attempt is recorded as aborted and {tid} is shown again",
    }


def _key(row: Mapping[str, Any]) -> tuple[str, int, int]:
    return (str(row["phase"]), int(row["trial_index"]), int(row["attempt"]))


def _trial_id(row: Mapping[str, Any]) -> str:
    return trial_id(
        str(row["phase"]), int(row["block"]), int(row["trial_in_block"]), int(row["trial_index"])
    )


def _unix(wall_time: Any) -> float | None:
    if not isinstance(wall_time, str):
        return None
    return dt.datetime.fromisoformat(wall_time.replace("Z", "+00:00")).timestamp()
