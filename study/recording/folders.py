"""A participant's folder: its ``session.json``, and the rules around the folder itself.

:func:`new_session` describes a new session from what the caller states
(:data:`INFO_KEYS`); :func:`create_folder` makes the folder and its table
subfolders durably; :func:`write_session` replaces ``session.json`` atomically;
a folder that holds data is never written over (:func:`exists_message` says
what it holds), and an aborted session's folder is moved aside whole when its
number is given out again (:func:`set_aside_aborted`).
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import platform
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from study.recording.durable import fsync_dir, make_dirs_durable, write_atomic
from study.recording.errors import RecordingError
from study.recording.schema import SCHEMA_VERSION, SESSION_FILE, SchemaError, read_session

INFO_KEYS = ("protocol_hash", "policy_hash", "scenario_set_hash", "block_order", "seeds")
"""What the caller of :meth:`~study.recording.writer.SessionRecorder.open` states about a new
session."""
TABLE_FOLDERS = ("trials", "steps", "questionnaire", "events")
"""The subfolders that hold one part file per record."""
ABORTED_DIR = "aborted"
"""Where a study keeps the folders of aborted sessions whose number was given out again."""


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


def new_session(study: str, participant: str, info: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``session.json`` of a new session (raises :class:`RecordingError` naming what
    ``info`` lacks); ``software`` is filled in if absent, other extra keys are kept."""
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
    session.update({k: v for k, v in info.items() if k not in session and k != "software"})
    return session


def create_folder(folder: Path) -> None:
    """Make a participant's folder and its table subfolders, every entry durable."""
    make_dirs_durable(folder)
    for name in TABLE_FOLDERS:
        (folder / name).mkdir(exist_ok=True)
    fsync_dir(folder)


def write_session(folder: Path, session: Mapping[str, Any]) -> None:
    """Replace ``session.json`` atomically (never half-written)."""
    text = json.dumps(session, indent=2, ensure_ascii=False) + "\n"
    write_atomic(folder / SESSION_FILE, text.encode("utf-8"))


def exists_message(folder: Path) -> str:
    """What a folder that already holds a session holds, and what to do instead."""
    status = "unknown status"
    with contextlib.suppress(SchemaError):
        status = read_session(folder)["status"]
    trials = len(list((folder / "trials").glob("*.parquet")))
    return (
        f"{folder} already holds a session ({status}, {trials} trial attempts recorded); "
        "recorded data is never overwritten: pass --resume to continue it, "
        "or choose another participant id"
    )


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
