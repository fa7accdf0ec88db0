"""Where a study's numbers come from: what ran its sessions, with which files, and when.

Read from the loaded sessions (:attr:`analysis.loading.StudyData.sessions`, one row per
``session.json``): the client modes that ran each session (``headsets``), the xvr
version and the protocol, scenario-set and policy hashes it recorded, its times, the
times it was resumed after a stop (``resumed_at``) and how many times a headset said
hello to it (the event log; more than one is a reconnection or a takeover).

A study any of whose sessions a virtual headset ran is marked ``SIMULATED DATA`` on the
report's first page, in ``results.md`` and on every figure (:func:`simulated_notice`).
A session recorded before xvr noted its client has an empty ``clients`` and counts as
"client not recorded": it is never taken for simulated, nor for a person.

>>> sessions = pd.DataFrame({"participant": ["P001", "P002", "P003"],
...                          "clients": ["sim", "sim", "xr"]})
>>> simulated_notice(sessions)
'SIMULATED DATA: 2 of the 3 sessions were run by virtual headsets (simulated participants, \
not people); 1 by the WebXR client in XR.'
"""

from __future__ import annotations

from collections import Counter

import pandas as pd

SIMULATED_MARK = "SIMULATED DATA"
"""The words on every page and figure of a study that virtual headsets ran."""
SIMULATED_MODE = "sim"
"""``hello.client.mode`` of the virtual headset (``study.sim.headset``)."""
CLIENT_NAMES = {
    "sim": "virtual headsets (simulated participants, not people)",
    "xr": "the WebXR client in XR",
    "desktop": "the web client in desktop mode",
    "native": "an installed app",
    "": "a client that was not recorded (a recording made before xvr noted it)",
}
"""What each client mode of the headset protocol's ``hello.client.mode`` is, in words."""


def client_counts(sessions: pd.DataFrame) -> Counter[str]:
    """Sessions per client mode (``sim``, ``xr``, ``desktop + xr`` for a session run by
    two clients, ``""`` where none is recorded), most sessions first."""
    clients = sessions["clients"] if "clients" in sessions else pd.Series([""] * len(sessions))
    return Counter(str(c) for c in clients.fillna(""))


def is_simulated(sessions: pd.DataFrame) -> bool:
    """Whether a virtual headset ran any of the sessions."""
    return any(SIMULATED_MODE in mode.split(" + ") for mode in client_counts(sessions))


def simulated_label(sessions: pd.DataFrame) -> str | None:
    """``SIMULATED DATA`` for a study a virtual headset ran any session of, else None."""
    return SIMULATED_MARK if is_simulated(sessions) else None


def simulated_notice(sessions: pd.DataFrame) -> str | None:
    """The first line of the report of a (partly) simulated study; None for one of people."""
    if not is_simulated(sessions):
        return None
    counts = client_counts(sessions)
    total = sum(counts.values())
    simulated = counts.pop(SIMULATED_MODE, 0)
    by = CLIENT_NAMES[SIMULATED_MODE]
    if not counts:
        every = "the one session was" if total == 1 else f"all {total} sessions were"
        return f"{SIMULATED_MARK}: {every} run by {by}."
    were = "was" if simulated == 1 else "were"
    parts = [f"{simulated} of the {total} sessions {were} run by {by}"]
    parts += [f"{n} by {_client_name(mode)}" for mode, n in counts.most_common()]
    return f"{SIMULATED_MARK}: " + "; ".join(parts) + "."


def clients_sentence(sessions: pd.DataFrame) -> str:
    """``24 sessions: 20 by the WebXR client in XR; 4 by ...``."""
    counts = client_counts(sessions)
    parts = [f"{n} by {_client_name(mode)}" for mode, n in counts.most_common()]
    return f"{_sessions(sum(counts.values()))}: " + "; ".join(parts)


def provenance_rows(
    sessions: pd.DataFrame, *, analysed_by: str, analysed_at: str | None = None
) -> list[tuple[str, str]]:
    """(what, value) rows: software, hashes, dates, clients and resumed sessions.

    ``analysed_by`` is the analysing package's version; ``analysed_at`` the date of the
    analysis (left out of ``results.md``, so that the same data give the same file).
    """
    rows = [("analysed by", f"xvr {analysed_by}" + (f", {analysed_at}" if analysed_at else ""))]
    rows.append(("recorded by", _tally(sessions, "xvr_version", prefix="xvr ")))
    for column, what in (
        ("protocol_hash", "protocol hash"),
        ("scenario_set_hash", "scenario set hash"),
        ("policy_hash", "policy hash"),
    ):
        rows.append((what, _tally(sessions, column)))
    if len(sessions):
        first = min(sessions["started_at"].astype(str))
        ended = sessions["ended_at"].dropna().astype(str)
        last = max(ended) if len(ended) else "still in progress"
        rows.append(("recorded", f"{first} to {last}"))
    rows.append(("clients", clients_sentence(sessions)))
    rows.append(("resumed sessions", resumed_text(sessions)))
    rows.append(("reconnections", reconnection_text(sessions)))
    return rows


def resumed_text(sessions: pd.DataFrame) -> str:
    """``P003 (resumed 2026-01-01T10:02:00Z)``, ... or ``none`` (``session.json``'s
    ``resumed_at``: a session continued with ``--resume`` after its server stopped)."""
    if "resumed_at" not in sessions:
        return "not recorded"
    resumed = sessions[sessions["resumed_at"].fillna("") != ""]
    if resumed.empty:
        return "none"
    return "; ".join(
        f"{p} (resumed {times})"
        for p, times in resumed[["participant", "resumed_at"]].to_numpy().tolist()
    )


def reconnection_text(sessions: pd.DataFrame) -> str:
    """The sessions a headset said hello to more than once (from the event log)."""
    if "connections" not in sessions or not (sessions["connections"] > 0).any():
        return "not recorded (no hello in the event logs)"
    again = sessions[sessions["connections"] > 1]
    if again.empty:
        return "none (one connection per session)"
    return "; ".join(
        f"{p} ({int(n)} connections)"
        for p, n in again[["participant", "connections"]].to_numpy().tolist()
    )


def _tally(sessions: pd.DataFrame, column: str, prefix: str = "") -> str:
    """``value`` when every session agrees, else ``a (20 sessions); b (4 sessions)``."""
    if column not in sessions or sessions.empty:
        return "not recorded"
    counts = Counter(str(v) for v in sessions[column].fillna(""))
    if len(counts) == 1:
        every = "the one session" if len(sessions) == 1 else f"all {len(sessions)} sessions"
        return f"{prefix}{next(iter(counts)) or 'not recorded'} ({every})"
    return "; ".join(
        f"{prefix}{value or 'not recorded'} ({_sessions(n)})" for value, n in counts.most_common()
    )


def _sessions(n: int) -> str:
    """``1 session``, ``2 sessions``."""
    return f"{n} session" + ("" if n == 1 else "s")


def _client_name(mode: str) -> str:
    """A session's client modes in words (two for a session two clients ran)."""
    if not mode:
        return CLIENT_NAMES[""]
    return " and ".join(CLIENT_NAMES.get(m, m) for m in mode.split(" + "))
