"""One live process owns a study's data folder: an OS file lock held for the server's life.

``xvr serve`` (and every server :func:`study.server.launch.start_study_server`
starts with a data folder) takes an exclusive ``fcntl.flock`` on
``DATA_DIR/STUDY/.xvr-serve.lock`` before it opens any participant folder,
and keeps the file open until it stops. The file holds who owns it, as JSON::

    {"pid": 4242, "machine": "lab-pc", "host": "0.0.0.0", "port": 8765,
     "study": "immersive-xai", "started": "2026-12-17T09:00:00+00:00",
     "console": "https://127.0.0.1:8765/?token=..."}

``console`` is the console's address as the owner printed it (scheme and token
included, so the file is readable by its owner only), once the server listens.

A second server of the same study (another terminal, another console start)
finds the lock taken and refuses, naming that holder. The kernel drops the
lock when the process ends in any way (a crash, SIGKILL), so there is no stale
lock to clean up; the JSON left behind is only read while the lock is held.
Since every writer of a participant folder is a server that holds its study's
lock, the lock of the study also guards each of its participant folders.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import time
from dataclasses import asdict, dataclass, replace
from datetime import UTC, datetime
from pathlib import Path

from study.server.errors import StudyBusyError

PROBE_RETRIES = 3
PROBE_WAIT_S = 0.05
"""A lock found taken is tried again this often: :func:`live_holder`'s shared probe is brief."""

LOCK_FILE = ".xvr-serve.lock"
"""The lock file's name inside a study's data folder (a dot file: no participant folder)."""


@dataclass(frozen=True)
class Holder:
    """Who owns a study: what the lock file says (a field is None if it could not be read)."""

    study: str
    pid: int | None = None
    machine: str | None = None
    host: str | None = None
    port: int | None = None
    started: str | None = None
    console: str | None = None

    def describe(self) -> str:
        """``pid 4242 on lab-pc, listening on 127.0.0.1:8765, since ...`` (what is known)."""
        parts = [f"pid {self.pid}" if self.pid is not None else "a process"]
        if self.machine:
            parts.append(f"on {self.machine}")
        if self.port is not None:
            parts.append(f"listening on {self.host or '?'}:{self.port}")
        if self.started:
            parts.append(f"since {self.started}")
        return " ".join(parts[:2]) + "".join(f", {p}" for p in parts[2:])


def lock_path(data_dir: str | Path, study: str) -> Path:
    """``DATA_DIR/STUDY/.xvr-serve.lock``."""
    return Path(data_dir) / study / LOCK_FILE


def busy_message(holder: Holder) -> str:
    """The refusal of a second server: who holds the study and what to do."""
    if holder.console is not None:
        console = f" (its console: {holder.console})"
    elif holder.port is not None:
        console = f" (its console: port {holder.port} of {_console_host(holder.host)})"
    else:
        console = ""
    stop = f"kill {holder.pid}" if holder.pid is not None else "stop it"
    return (
        f"study {holder.study} is already served by another xvr serve: {holder.describe()}; "
        f"one process at a time owns a study's data. Use that server{console}, or stop it "
        f"first (Ctrl-C in its terminal, or {stop}), then start this one again"
    )


def _console_host(host: str | None) -> str:
    return "127.0.0.1" if host in (None, "", "0.0.0.0", "::") else str(host)


class StudyLock:
    """The held lock of one study; :meth:`release` (or the process's end) frees it."""

    def __init__(self, path: Path, fd: int, holder: Holder) -> None:
        self.path = path
        self.holder = holder
        self._fd: int | None = fd

    @classmethod
    def acquire(cls, data_dir: str | Path, study: str, *, host: str, port: int | None) -> StudyLock:
        """Take the study's lock or raise :class:`StudyBusyError` naming its holder."""
        path = lock_path(data_dir, study)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)  # not inherited by exec'd children
        for attempt in range(PROBE_RETRIES + 1):
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                    os.close(fd)
                    raise
                if attempt == PROBE_RETRIES:
                    os.close(fd)
                    raise StudyBusyError(busy_message(read_holder(path, study))) from None
                time.sleep(PROBE_WAIT_S)  # a live_holder probe is brief
        holder = Holder(
            study=study,
            pid=os.getpid(),
            machine=socket.gethostname(),
            host=host,
            port=port or None,
            started=datetime.now(UTC).isoformat(timespec="seconds"),
        )
        lock = cls(path, fd, holder)
        os.fchmod(fd, 0o600)  # it will hold the console's token; an older file was 0o644
        lock._write()
        return lock

    @property
    def held(self) -> bool:
        return self._fd is not None

    def update(self, *, port: int, console: str | None = None) -> None:
        """Record the bound port once the server listens (``--port 0`` is known only then),
        and the console's address as printed (None: keep the one recorded)."""
        self.holder = replace(self.holder, port=port, console=console or self.holder.console)
        self._write()

    def release(self) -> None:
        """Unlock and close (idempotent); the file stays, its contents no longer count."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)

    def _write(self) -> None:
        if self._fd is None:
            return
        data = (json.dumps(asdict(self.holder)) + "\n").encode()
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, data, 0)


def read_holder(path: Path, study: str) -> Holder:
    """What a lock file says about its holder (unknown fields None if it is unreadable)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return Holder(study=study)
    if not isinstance(data, dict):
        return Holder(study=study)

    def whole(key: str) -> int | None:
        value = data.get(key)
        return value if isinstance(value, int) and not isinstance(value, bool) else None

    def text(key: str) -> str | None:
        value = data.get(key)
        return value if isinstance(value, str) else None

    return Holder(
        study=study,
        pid=whole("pid"),
        machine=text("machine"),
        host=text("host"),
        port=whole("port"),
        started=text("started"),
        console=text("console"),
    )


def live_holder(data_dir: str | Path, study: str) -> Holder | None:
    """The process that owns ``study`` now, or None if nobody does (probes without waiting)."""
    path = lock_path(data_dir, study)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return read_holder(path, study)
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def live_holders(data_dir: str | Path) -> list[Holder]:
    """Every study under ``data_dir`` that a live process owns now."""
    root = Path(data_dir)
    try:
        folders = sorted(p.parent for p in root.glob(f"*/{LOCK_FILE}"))
    except OSError:
        return []
    return [h for f in folders if (h := live_holder(root, f.name)) is not None]


# -- the port ------------------------------------------------------------------------------------

CONSOLE_TITLE = "xvr experimenter console"
"""The console page's title: how a port held by an ``xvr serve`` of another data folder is told."""


def port_is_free(host: str, port: int) -> bool:
    """Whether ``host:port`` can be bound now, as aiohttp binds it (``SO_REUSEADDR``)."""
    if port == 0:
        return True
    try:
        infos = socket.getaddrinfo(
            host or None, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )
    except OSError:
        return True  # an unknown host fails at bind time with its own message
    for family, kind, proto, _, address in infos:
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind(address)
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    return False
                raise
    return True


def port_in_use_message(host: str, port: int, data_dir: str | Path | None) -> str:
    """Which port is taken, whether an ``xvr serve`` holds it, and the ``--port 0`` way out."""
    owner = next((h for h in live_holders(data_dir) if h.port == port), None) if data_dir else None
    if owner is not None:
        who = f"by another xvr serve (study {owner.study}, {owner.describe()})"
    elif _answers_as_console(host, port):
        who = "by another xvr serve (its console answers there; it records to another data folder)"
    else:
        who = "by another program (no xvr serve console answers there)"
    return (
        f"port {port} on {host or 'every interface'} is already in use {who}; "
        f"start with --port 0 to take any free port (the one taken is printed), "
        f"or --port N for another"
    )


def _answers_as_console(host: str, port: int) -> bool:
    import urllib.request

    url = f"http://{_console_host(host)}:{port}/"
    try:
        with urllib.request.urlopen(url, timeout=2) as response:
            return CONSOLE_TITLE in response.read(4096).decode("utf-8", "replace")
    except (OSError, ValueError):
        return False
