"""Durable file primitives: atomic replace (bytes or a parquet table) and an fsynced
append-only log of strict JSON lines.

A file written by :func:`write_atomic` is either absent or complete on disk:
the bytes go to a temporary file in the same folder, which is flushed,
fsynced and renamed over the target, and then the folder itself is fsynced so
the rename survives a power loss. :class:`AppendLog` fsyncs every line it
appends; a torn last line (a crash mid-write) is skipped on reading.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

TEMP_SUFFIX = ".tmp"
"""Suffix of files being written; a leftover one is an unfinished write and is ignored."""


def fsync_dir(folder: Path) -> None:
    """Make a folder's entries (new files, renames) durable."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that ``path`` is never seen half-written.

    If the write fails (a full disk), the temporary file is removed, so the
    space it took is free again and calling this again once there is room works.
    """
    temp = path.with_name(f".{path.name}.{os.getpid()}{TEMP_SUFFIX}")
    try:
        with open(temp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_table_atomic(path: Path, table: pa.Table) -> None:
    """Write ``table`` as a parquet file at ``path`` with :func:`write_atomic`."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_atomic(path, sink.getvalue().to_pybytes())


def make_dirs_durable(folder: Path) -> None:
    """Create ``folder`` and its missing parents, fsyncing each new entry's parent."""
    missing = []
    current = folder
    while not current.exists():
        missing.append(current)
        current = current.parent
    for created in reversed(missing):
        created.mkdir()
        fsync_dir(created.parent)


def json_safe(value: Any) -> Any:
    """``value`` as strict JSON values: non-finite floats become None, NumPy values Python ones.

    JSON has no NaN (a trial's tau may be NaN); the event log, ``session.json`` and the
    console's frames all pass their payloads through this one function.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist"):  # NumPy arrays and scalars
        return json_safe(value.tolist())
    return value


def to_json_line(record: dict[str, Any]) -> bytes:
    """One compact JSON line (NaN is not JSON: callers pass :func:`json_safe` values)."""
    return (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode("utf-8")


class AppendLog:
    """A JSON-lines file opened for appending; :meth:`append` fsyncs each line by default.

    Lines are written unbuffered, whole or not at all: a line the disk had no
    room for is cut off again, so the log never holds half a line followed by
    more lines, and the same line can be appended once there is room.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        created = not path.exists()
        if not created:
            _drop_torn_tail(path)
        self._handle = open(path, "ab", buffering=0)  # noqa: SIM115 - held open for the session
        self._size = self._handle.seek(0, os.SEEK_END)
        if created:
            fsync_dir(path.parent)

    def append(self, record: dict[str, Any], *, sync: bool = True) -> None:
        """Append one line; with ``sync`` (the default) it is on disk when this returns."""
        line = memoryview(to_json_line(record))
        try:
            written = 0
            while written < len(line):
                written += self._handle.write(line[written:]) or 0
            if sync:
                os.fsync(self._handle.fileno())
        except BaseException:
            os.truncate(self._handle.fileno(), self._size)
            raise
        self._size += len(line)

    def sync(self) -> None:
        """Make every appended line durable."""
        os.fsync(self._handle.fileno())

    def close(self) -> None:
        self._handle.close()


def _drop_torn_tail(path: Path) -> None:
    """Cut a last line left unfinished by a crash, so the next append starts a fresh line."""
    with open(path, "rb+") as handle:
        data = handle.read()
        if data and not data.endswith(b"\n"):
            handle.truncate(data.rfind(b"\n") + 1)
            handle.flush()
            os.fsync(handle.fileno())


def read_json_lines(path: Path) -> Iterator[dict[str, Any]]:
    """The complete records of a JSON-lines log; a torn last line from a crash is skipped."""
    if not path.exists():
        return
    with open(path, "rb") as handle:
        for line in handle:
            if not line.endswith(b"\n"):
                return  # the write in progress when the process died
            yield json.loads(line)
