"""The order ledger: which participant number (and so which counterbalanced order) runs next.

The ledger is an append-only audit trail, one JSON object per line::

    {"time": "2026-12-13T09:00:00.123456+00:00", "action": "assign", "participant": 3,
     "reason": null, "forced": false}

with ``action`` one of ``assign``, ``complete``, ``abort``. Its state is derived
by replaying the trail (:func:`replay`); nothing is ever rewritten. Rules:

- :meth:`Ledger.assign_next` hands out a number that is neither completed nor
  in progress, so only completed sessions use up an order and an aborted
  session frees its number for the next person: the smallest one whose block
  order has the fewest completed sessions (:meth:`LedgerState.next_number`).
  A number left in progress by a crash thus has its order run by the first
  number of that order handed out later, not skipped: 24 completed sessions
  always cover the 24 orders.
- While a number is in progress (an interrupted session), the next number is
  handed out only when asked to skip it with a reason, recorded in the trail
  (:func:`check_next`): the interrupted session is resumed or aborted first.
- Assigning a participant who is in progress or completed is an error unless
  forced with a reason (recorded in the trail).
- Only a participant in progress can be completed or aborted; an abort needs a reason.

Every append is flushed and fsynced under an exclusive ``flock``, so two
consoles cannot hand out one number twice; a refused action is refused before the
file (or its folder) is created and a crash loses at most the line
being written (a torn last line is reported, never silently dropped).
"""

from __future__ import annotations

import enum
import fcntl
import json
import os
import re
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any, Literal

from study import data_root
from study.design.errors import LedgerError
from study.participants import participant_label

STUDY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
"""A study name is a folder name: letters, digits, ``_`` and ``-``, at most 64."""

Action = Literal["assign", "complete", "abort"]
ACTIONS: tuple[Action, ...] = ("assign", "complete", "abort")


class Status(enum.Enum):
    """A participant number's state in the ledger."""

    FREE = "free"
    IN_PROGRESS = "in progress"
    COMPLETED = "completed"


@dataclass(frozen=True)
class LedgerEvent:
    """One line of the audit trail."""

    time: str
    action: Action
    number: int
    """The participant number (written as the line's ``participant``)."""
    reason: str | None = None
    forced: bool = False


def event_line(event: LedgerEvent) -> dict[str, Any]:
    """The trail's line for ``event``: the number is written as ``participant``, as always."""
    return {
        "time": event.time,
        "action": event.action,
        "participant": event.number,
        "reason": event.reason,
        "forced": event.forced,
    }


def event_from_line(line: Mapping[str, Any]) -> LedgerEvent:
    """The event a trail line records (:func:`event_line` read back); ``KeyError`` or
    ``TypeError`` when a key is missing or unknown."""
    fields = dict(line)
    number = fields.pop("participant")
    return LedgerEvent(number=number, **fields)


@dataclass(frozen=True)
class ParticipantRecord:
    """What the trail says about one participant number."""

    status: Status
    assignments: int
    completions: int
    aborts: int


@dataclass(frozen=True)
class LedgerState:
    """The ledger's state: a record per participant number that appears in the trail."""

    records: dict[int, ParticipantRecord]
    order_count: int = 1
    """How many counterbalanced block orders the study has; participant ``p`` runs order
    ``(p - 1) mod order_count``. 1: no orders known, the smallest free number is next."""

    def status(self, number: int) -> Status:
        record = self.records.get(number)
        return record.status if record else Status.FREE

    @property
    def completed(self) -> tuple[int, ...]:
        return tuple(sorted(p for p, r in self.records.items() if r.status is Status.COMPLETED))

    @property
    def in_progress(self) -> tuple[int, ...]:
        return tuple(sorted(p for p, r in self.records.items() if r.status is Status.IN_PROGRESS))

    def next_number(self) -> int:
        """The free number (neither completed nor in progress) that runs the block order with
        the fewest completed sessions; the smallest such number.

        With nothing in progress that is the smallest free number. With number 5 of 24
        orders left in progress by a crash and 1-4 and 6-24 completed, it is 29: order 4
        again, not number 25's order 0 a second time.
        """
        runs = [0] * self.order_count
        for p in self.completed:
            runs[(p - 1) % self.order_count] += 1
        fewest = min(runs)
        orders = [order for order in range(self.order_count) if runs[order] == fewest]
        return min(self._first_free(order + 1) for order in orders)

    def _first_free(self, p: int) -> int:
        """The smallest free number from ``p`` on that runs ``p``'s block order."""
        while self.status(p) is not Status.FREE:
            p += self.order_count
        return p


def replay(events: Iterable[LedgerEvent], *, order_count: int = 1) -> LedgerState:
    """Derive the state from the trail; the last event decides, a completion is never undone.

    A participant is in progress after an ``assign`` until its ``complete`` or
    ``abort``; after an abort it is completed if any earlier session of it
    completed, otherwise free.
    """
    counts: dict[int, list[int]] = {}
    last: dict[int, Action] = {}
    for event in events:
        tally = counts.setdefault(event.number, [0, 0, 0])
        tally[ACTIONS.index(event.action)] += 1
        last[event.number] = event.action
    records = {}
    for p, (assignments, completions, aborts) in counts.items():
        if last[p] == "assign":
            status = Status.IN_PROGRESS
        else:
            status = Status.COMPLETED if completions else Status.FREE
        records[p] = ParticipantRecord(status, assignments, completions, aborts)
    return LedgerState(records, order_count)


def check_assign(state: LedgerState, number: int, *, force: bool, reason: str | None) -> None:
    """Raise :class:`LedgerError` unless participant ``number`` may be assigned now."""
    _check_number(number)
    if force and not (reason and reason.strip()):
        raise LedgerError("a forced assignment needs a reason (--reason TEXT) for the audit trail")
    status = state.status(number)
    if status is not Status.FREE and not force:
        raise LedgerError(
            f"participant {number} is already {status.value}; pick another number, or "
            f"if this is intended (e.g. re-running lost data) force it with a reason: "
            f"--force --reason TEXT"
        )


SKIP_OPTION = "--skip-interrupted REASON"
"""How the command line asks to hand out the next number while one is in progress."""


def in_progress_problem(state: LedgerState, study: str, skip: str = SKIP_OPTION) -> str | None:
    """Why the next number is not handed out now (numbers left in progress), or None.

    Names each interrupted participant and how to resume or abort it, and ``skip``.
    """
    waiting = state.in_progress
    if not waiting:
        return None
    first = waiting[0]
    names = ", ".join(participant_label(p) for p in waiting)
    verb = "is" if len(waiting) == 1 else "are"
    return (
        f"{names} {verb} still in progress in the order ledger of {study} (an interrupted "
        f"session): resume it (xvr serve --study {study} --participant {first} --resume, or "
        f"Resume in the console) or abort it (Abort in the console, or xvr design abort {first} "
        f"--study {study} --reason TEXT), so its block order is run; to hand out the next "
        f"number anyway, pass {skip}"
    )


def check_next(state: LedgerState, study: str, skip_interrupted: str | None) -> None:
    """Raise :class:`LedgerError` unless the next number may be handed out now.

    ``skip_interrupted``: the reason to hand it out although a number is in progress.
    """
    if skip_interrupted is not None and not skip_interrupted.strip():
        raise LedgerError("--skip-interrupted needs a reason for the audit trail")
    problem = in_progress_problem(state, study)
    if problem is not None and skip_interrupted is None:
        raise LedgerError(problem)


def skip_note(state: LedgerState, skip_interrupted: str | None) -> str | None:
    """The reason recorded with a number handed out past the numbers in progress, or None."""
    if skip_interrupted is None or not state.in_progress:
        return None
    skipped = ", ".join(participant_label(p) for p in state.in_progress)
    return f"skipped the interrupted {skipped}: {skip_interrupted.strip()}"


def check_finish(state: LedgerState, number: int, action: Action, reason: str | None) -> None:
    """Raise :class:`LedgerError` unless participant ``number`` may be completed or aborted."""
    _check_number(number)
    if action == "abort" and not (reason and reason.strip()):
        raise LedgerError("an abort needs a reason (--reason TEXT) for the audit trail")
    status = state.status(number)
    if status is not Status.IN_PROGRESS:
        raise LedgerError(
            f"cannot {action} participant {number}: it is {status.value}, not in progress; "
            "assign it first"
        )


def _check_number(number: object) -> None:
    if isinstance(number, bool) or not isinstance(number, int) or number < 1:
        raise LedgerError(f"a participant number is a whole number from 1, got {number!r}")


def study_name_problem(name: object) -> str | None:
    """Why ``name`` (stripped) cannot be a study (a data and ledger folder name), or None.

    Every command that takes ``--study`` (``xvr serve``, ``xvr design``, the
    console, ``xvr simulate``) checks it with this one rule.
    """
    text = name.strip() if isinstance(name, str) else ""
    if STUDY_NAME.fullmatch(text):
        return None
    return (
        f"study name {name!r} cannot be a folder name; use letters, digits, _ and - "
        "(at most 64, starting with a letter or digit, e.g. immersive-xai)"
    )


def uncovered_orders(state: LedgerState, order_count: int) -> list[tuple[int, tuple[int, ...]]]:
    """Block orders (0-based index) not yet run by a completed session, with the numbers in
    progress that hold them, among the orders of every cycle the completed sessions reach.

    Participant ``p`` runs order ``(p - 1) mod order_count``. With 24 orders and
    numbers 1-23 and 25 completed, order 23 (participant 24's) is uncovered:
    24 completed sessions then cover only 23 orders.
    """
    if order_count < 1:
        return []
    highest = max((*state.completed, *state.in_progress), default=0)
    covered = {(p - 1) % order_count for p in state.completed}
    reach = min(order_count, highest)
    return [
        (order, tuple(p for p in state.in_progress if (p - 1) % order_count == order))
        for order in range(reach)
        if order not in covered
    ]


def default_ledger_path(study: str, folder: Path | None = None) -> Path:
    """``<folder>/<study>.jsonl``, by default under the data root's ``ledger/`` (never the package).

    In the repository that is ``data/ledger/`` (git-ignored: it holds session history, not design).
    """
    return (data_root.ledgers() if folder is None else folder) / f"{study}.jsonl"


def _now() -> str:
    return datetime.now(UTC).isoformat()


class Ledger:
    """The audit-trail file of one study, with the guarded actions the session controller calls.

    Parameters
    ----------
    path
        The JSON-lines file; created (with its folder) on the first action.
    clock
        Returns the ISO-8601 time stamped on each event (UTC now by default).
    """

    def __init__(
        self, path: str | Path, *, clock: Callable[[], str] = _now, order_count: int = 1
    ) -> None:
        self.path = Path(path)
        self.clock = clock
        self.order_count = order_count

    def events(self) -> list[LedgerEvent]:
        """The trail as recorded (empty if the file does not exist yet)."""
        if not self.path.exists():
            return []
        with self.path.open("r", encoding="utf-8") as handle:
            return list(self._parse(handle))

    def state(self) -> LedgerState:
        return replay(self.events(), order_count=self.order_count)

    def assign_next(self, *, study: str = "", skip_interrupted: str | None = None) -> int:
        """Assign and return the next participant number (:meth:`LedgerState.next_number`).

        Refused while a number is in progress, unless ``skip_interrupted`` gives the reason
        (recorded with the assignment); ``study`` names the study in the refusal.
        """
        name = study or self.path.stem
        check_next(self.state(), name, skip_interrupted)  # a refusal creates no file
        with self._locked() as handle:
            state = replay(self._parse(handle), order_count=self.order_count)
            check_next(state, name, skip_interrupted)
            number = state.next_number()
            event = LedgerEvent(self.clock(), "assign", number, skip_note(state, skip_interrupted))
            self._append(handle, event)
        return number

    def assign(self, number: int, *, force: bool = False, reason: str | None = None) -> int:
        """Assign a chosen participant number (an error if taken, unless forced with a reason)."""
        check_assign(self.state(), number, force=force, reason=reason)  # no file if refused
        with self._locked() as handle:
            state = replay(self._parse(handle), order_count=self.order_count)
            check_assign(state, number, force=force, reason=reason)
            event = LedgerEvent(self.clock(), "assign", number, reason, force)
            self._append(handle, event)
        return number

    def mark_completed(self, number: int) -> None:
        """Record that participant ``number``'s session finished: its order is used up."""
        self._finish(number, "complete", None)

    def mark_aborted(self, number: int, reason: str) -> None:
        """Record that participant ``number``'s session was aborted: the number is free again."""
        self._finish(number, "abort", reason)

    def _finish(self, number: int, action: Action, reason: str | None) -> None:
        check_finish(self.state(), number, action, reason)  # a refusal creates no file
        with self._locked() as handle:
            state = replay(self._parse(handle), order_count=self.order_count)
            check_finish(state, number, action, reason)
            self._append(handle, LedgerEvent(self.clock(), action, number, reason))

    @contextmanager
    def _locked(self) -> Iterator[IO[str]]:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a+", encoding="utf-8") as handle:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
            try:
                handle.seek(0)
                yield handle
            finally:
                fcntl.flock(handle.fileno(), fcntl.LOCK_UN)

    def _parse(self, lines: Iterable[str]) -> Iterator[LedgerEvent]:
        for line_number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                event = event_from_line(json.loads(line))
                valid = event.action in ACTIONS and isinstance(event.number, int)
            except (json.JSONDecodeError, TypeError, KeyError) as exc:
                raise self._damaged(line_number, str(exc)) from exc
            if not valid:
                raise self._damaged(
                    line_number, f"unknown action or participant in {line.strip()!r}"
                )
            yield event

    def _damaged(self, line_number: int, problem: str) -> LedgerError:
        return LedgerError(
            f"{self.path}: line {line_number} is damaged ({problem}); the file is an append-only "
            "audit trail: fix or remove that line by hand (a crash can leave a torn last "
            "line), never delete the file"
        )

    @staticmethod
    def _append(handle: IO[str], event: LedgerEvent) -> None:
        handle.seek(0, os.SEEK_END)
        handle.write(json.dumps(event_line(event)) + "\n")
        handle.flush()
        os.fsync(handle.fileno())
