"""The study's pairing token, kept in the data root beside the certificate.

A headset is paired once (the token is in the page's address, or typed into a
native app); a restarted ``xvr serve`` must not pair it again. So the token of
a study lives in ``DATA_ROOT/certs/STUDY.token``, readable by its owner only,
and every start reuses it; ``xvr serve --new-token`` replaces it.
"""

from __future__ import annotations

import contextlib
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from study.server.errors import ServeError
from study.server.handshake import new_token, token_problem

TOKEN_SUFFIX = ".token"


@dataclass(frozen=True)
class KeptToken:
    """The study's pairing token, where it is kept, and whether this start made it."""

    token: str
    path: Path | None
    """None: a token given for this run (``--token``), kept nowhere."""
    created: bool


def token_path(folder: Path, study: str) -> Path:
    """Where the pairing token of ``study`` is kept (``folder`` is the certificate's)."""
    return Path(folder) / f"{study}{TOKEN_SUFFIX}"


def kept_token(folder: Path, study: str, *, rotate: bool = False) -> KeptToken:
    """The study's kept pairing token, made (owner-only) if there is none or ``rotate``.

    Raises :class:`ServeError` when the kept file holds no usable token (it names
    the file and ``--new-token``); a file others could read is made owner-only.
    """
    path = token_path(folder, study)
    if not rotate and path.exists():
        token = path.read_text(encoding="utf-8").strip()
        problem = token_problem(token)
        if problem is not None:
            raise ServeError(
                f"{path} holds no usable pairing token ({problem.removeprefix('--token ')}); "
                "start with --new-token to make a new one (headsets must then be paired again)"
            )
        if stat.S_IMODE(path.stat().st_mode) & 0o077:
            path.chmod(0o600)
        return KeptToken(token, path, created=False)
    token = new_token()
    write_owner_only(path, token + "\n")
    return KeptToken(token, path, created=True)


def write_owner_only(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, readable and writable by the owner only."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    with contextlib.suppress(FileNotFoundError):
        partial.unlink()
    descriptor = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "w", encoding="utf-8") as file:
        file.write(text)
        file.flush()
        os.fsync(file.fileno())
    os.replace(partial, path)
