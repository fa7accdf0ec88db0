"""The study's pairing token, kept in the data root beside the certificate.

A headset is paired once (the token is in the page's address, or typed into a
native app); a restarted ``xvr serve`` must not pair it again. So the token of
a study lives in ``DATA_ROOT/certs/STUDY.token``, readable by its owner only,
and every start reuses it; ``xvr serve --new-token`` replaces it. The console
token (:func:`kept_console_token`) is kept the same way, one per data root.
"""

from __future__ import annotations

import contextlib
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from study.sansio.handshake import new_token, token_problem
from study.server.errors import ServeError

TOKEN_SUFFIX = ".token"


@dataclass(frozen=True)
class KeptToken:
    """A kept token (a study's pairing or the console token), where, and if this start made it."""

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
    remedy = "start with --new-token to make a new one (headsets must then be paired again)"
    return _kept(token_path(folder, study), "pairing token", remedy, rotate=rotate)


CONSOLE_TOKEN_FILE = "console-token"
"""The console token's file in the certificate folder (no study's ``STUDY.token`` is it)."""


def kept_console_token(folder: Path) -> KeptToken:
    """The token every experimenter console presents, kept like a pairing token.

    One per data root (``folder/console-token``), reused at every start so an
    open console and its cookie survive a restart; delete the file to rotate it.
    """
    remedy = "delete it to make a new one (consoles then need the newly printed address)"
    return _kept(Path(folder) / CONSOLE_TOKEN_FILE, "console token", remedy, rotate=False)


def _kept(path: Path, what: str, remedy: str, *, rotate: bool) -> KeptToken:
    if not rotate and path.exists():
        token = path.read_text(encoding="utf-8").strip()
        problem = token_problem(token)
        if problem is not None:
            raise ServeError(
                f"{path} holds no usable {what} ({problem.removeprefix('--token ')}); {remedy}"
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
