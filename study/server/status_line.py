"""``xvr serve``'s status line: which headset waits, kept in one line of the terminal.

A headset that connects before its session starts is refused ``not_started`` and
knocks again every couple of seconds, as does a second device refused
``device_busy``; one log line per knock would push the console's address and the
pairing token off the screen. Instead :class:`HeadsetStatus` (pure) folds the
hub's events (``headset_waiting``, ``takeover``, ``connection``) into one
:class:`Status`, and :class:`StatusLine` shows it: on a terminal it rewrites the
line in place (log lines are printed above it), elsewhere (a file, a pipe) it
writes a line only when what the status says changes, never one per knock.
"""

from __future__ import annotations

import logging
import shutil
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, TextIO

from study.server.hub import EventFanOut

CLEAR_LINE = "\r\x1b[K"
"""Back to the line's start and erase it (ANSI), before a redraw or a log line above it."""


@dataclass(frozen=True)
class Status:
    """What the line says: ``text`` in full, ``key`` the same without tries and times (a
    change of ``key`` is a change worth a line where the line cannot be rewritten)."""

    text: str
    key: tuple[str, ...]


@dataclass
class _Tries:
    count: int = 0
    last: str = ""

    def knock(self, clock: str) -> None:
        self.count += 1
        self.last = clock

    def detail(self) -> str:
        tries = "1 try" if self.count == 1 else f"{self.count} tries"
        return f"{tries}, last at {self.last}"


@dataclass
class HeadsetStatus:
    """The headsets the experimenter may be waiting on, folded from the hub's events."""

    knocking: dict[str, _Tries] = field(default_factory=dict)
    """Devices refused ``not_started``: no session runs for them yet."""
    asking: dict[tuple[str, str], _Tries] = field(default_factory=dict)
    """(participant, device) refused ``device_busy``: another headset holds the session."""
    links: dict[str, tuple[str | None, bool]] = field(default_factory=dict)
    """Per participant: the session's headset and whether it is connected."""

    def apply(self, event: Mapping[str, Any], clock: str) -> bool:
        """Fold one hub event in (``clock``: the wall time to show); whether it concerned us."""
        kind, device = event.get("kind"), event.get("device_id")
        participant = str(event.get("participant"))
        if kind == "headset_waiting" and isinstance(device, str):
            self.knocking.setdefault(device, _Tries()).knock(clock)
        elif kind == "takeover" and isinstance(device, str):
            if event.get("event") == "takeover_refused":
                self.asking.setdefault((participant, device), _Tries()).knock(clock)
            elif event.get("event") == "takeover":
                self.asking.pop((participant, device), None)
        elif kind == "connection":
            connected = bool(event.get("connected"))
            self.links[participant] = (device if isinstance(device, str) else None, connected)
            if connected and isinstance(device, str):
                self.knocking.pop(device, None)
                self.asking.pop((participant, device), None)
        else:
            return False
        return True

    def status(self) -> Status | None:
        """The one line (None: nothing to say yet)."""
        parts: list[tuple[str, str]] = []
        for participant, (device, connected) in self.links.items():
            name = f"headset {device}" if device else "the headset"
            said = "connected" if connected else "disconnected, waiting for it to come back"
            parts.append((f"{participant}: {name} {said}", ""))
        for (participant, device), tries in self.asking.items():
            parts.append(
                (
                    f"headset {device} asks for {participant}'s session: Allow it in the "
                    "console, or ignore it",
                    tries.detail(),
                )
            )
        for device, tries in self.knocking.items():
            parts.append(
                (f"headset {device} waits for a session: start one in the console", tries.detail())
            )
        if not parts:
            return None
        text = "; ".join(f"{said} ({detail})" if detail else said for said, detail in parts)
        return Status(text, tuple(said for said, _ in parts))


def terminal_width() -> int:
    return shutil.get_terminal_size().columns


class StatusLine:
    """Shows a :class:`Status` on ``stream``: rewritten in place on a terminal, else a line
    per change; :meth:`above` prints a log line without tearing the status line."""

    def __init__(
        self,
        stream: TextIO,
        *,
        in_place: bool | None = None,
        width: Callable[[], int] = terminal_width,
        clock: Callable[[], str] = lambda: datetime.now().strftime("%H:%M:%S"),
    ) -> None:
        self.stream = stream
        self.in_place = stream.isatty() if in_place is None else in_place
        self.width = width
        self.clock = clock
        self._drawn = ""
        self._key: tuple[str, ...] | None = None
        self._lock = threading.Lock()  # log records may come from the recorder's threads

    def show(self, status: Status | None) -> None:
        """The new status: redrawn on a terminal; elsewhere written when its key changed."""
        with self._lock:
            if self.in_place:
                self._drawn = "" if status is None else f"status: {status.text}"
                self.stream.write(CLEAR_LINE + self._fitted())
            elif status is not None and status.key != self._key:
                self.stream.write(f"{self.clock()} status: {status.text}\n")
            self._key = None if status is None else status.key
            self.stream.flush()

    def above(self, line: str) -> None:
        """Print ``line`` (a log record) with the status line kept below it."""
        with self._lock:
            if self.in_place and self._drawn:
                self.stream.write(f"{CLEAR_LINE}{line}\n{self._fitted()}")
            else:
                self.stream.write(f"{line}\n")
            self.stream.flush()

    def close(self) -> None:
        """End the status line (the next output starts on a line of its own)."""
        with self._lock:
            if self.in_place and self._drawn:
                self.stream.write("\n")
                self.stream.flush()
            self._drawn = ""

    def _fitted(self) -> str:
        """The drawn line cut to the terminal's width: a wrapped line cannot be rewritten."""
        room = max(self.width() - 1, 10)
        return self._drawn if len(self._drawn) <= room else self._drawn[: room - 1] + "…"


class StatusLogHandler(logging.Handler):
    """A logging handler that prints every record above the :class:`StatusLine`."""

    def __init__(self, line: StatusLine) -> None:
        super().__init__()
        self.line = line

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.line.above(self.format(record))
        except Exception:
            self.handleError(record)


async def follow(hub: EventFanOut, line: StatusLine) -> None:
    """Keep ``line`` up to date with ``hub``'s events until cancelled."""
    queue = hub.subscribe()
    status = HeadsetStatus()
    try:
        while True:
            event = await queue.get()
            if status.apply(event, line.clock()):
                line.show(status.status())
    finally:
        hub.unsubscribe(queue)
        line.close()
