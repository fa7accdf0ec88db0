"""Integrity checks of recorded sessions: the event log and the timestamps.

Pure functions on the loaded frames; the pipeline decides what follows.

- :func:`event_log_problems`: a participant folder written by two processes at
  once (two ``xvr serve`` on one study) shows duplicated event seqs, a second
  ``session_started``, or one trial attempt begun twice. One process never
  writes any of these (a resume continues the seqs and numbers a new attempt).
- :func:`timestamp_violations`: per trial, the session-clock times must not
  run backwards (``t_shown <= t_start <= t_drive_end <= t_hold_end <=
  t_confirmed``, nulls skipped), ``response_time_s`` must be >= 0, and the
  recorded steps of one attempt must have nondecreasing ``t``.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow as pa

TRIAL_TIMES = ("t_shown", "t_start", "t_drive_end", "t_hold_end", "t_confirmed")
"""The trial's session-clock times in the order they happen."""
TRIAL_KEYS = ["participant", "phase", "trial_index", "attempt"]
VIOLATION_COLUMNS = [*TRIAL_KEYS, "check", "detail"]


def event_log_problems(events: pd.DataFrame) -> dict[str, str]:
    """Participant -> what shows that their event log holds more than one run at a time.

    ``events`` has columns ``participant``, ``seq``, ``kind`` and ``trial``
    (``phase/trial_index/attempt`` of a ``trial_begin`` event, else empty).
    """
    problems: dict[str, str] = {}
    for participant, log in events.groupby("participant", sort=True):
        found = []
        seq = log["seq"]
        repeated = seq[seq.duplicated(keep="first")]
        if len(repeated):
            shown = ", ".join(str(s) for s in sorted(set(repeated.tolist()))[:5])
            found.append(f"{len(repeated)} duplicated event seq(s) (first: {shown})")
        starts = int((log["kind"] == "session_started").sum())
        if starts > 1:
            found.append(f"{starts} session_started events (one run starts a session once)")
        begun = log.loc[log["kind"] == "trial_begin", "trial"]
        twice = sorted(set(begun[begun.duplicated()].tolist()))
        if twice:
            found.append(
                f"trial attempt(s) begun twice: {', '.join(twice[:5])}"
                + (f" and {len(twice) - 5} more" if len(twice) > 5 else "")
            )
        if found:
            problems[str(participant)] = "; ".join(found)
    return problems


def trial_begin_key(payload: str) -> str:
    """``phase/trial_index/attempt`` of a ``trial_begin`` event's JSON payload."""
    try:
        keys = json.loads(payload)
        return f"{keys['phase']}/{int(keys['trial_index'])}/{int(keys['attempt'])}"
    except (ValueError, KeyError, TypeError):
        return f"unreadable trial_begin payload {payload[:60]!r}"


def timestamp_violations(trials: pd.DataFrame, steps: pa.Table | None) -> pd.DataFrame:
    """One row per violated timestamp rule: the trial's keys, the ``check`` and a ``detail``."""
    rows: list[pd.DataFrame] = []
    present = [c for c in TRIAL_TIMES if c in trials]
    times = trials[present].astype(float)
    # each time against the latest earlier time that was recorded (nulls skipped)
    previous = times.ffill(axis=1).shift(axis=1)
    recorded_as = pd.DataFrame([present] * len(times), index=times.index, columns=present)
    recorded_as = recorded_as.where(times.notna())
    previous_name = recorded_as.ffill(axis=1).shift(axis=1)
    for column in present[1:]:
        bad = times[column].notna() & previous[column].notna() & (times[column] < previous[column])
        if bad.any():
            rows.append(
                trials.loc[bad, TRIAL_KEYS].assign(
                    check=f"{column} before an earlier time",
                    detail=[
                        f"{column} = {y:.3f} s < {name} = {x:.3f} s"
                        for y, name, x in zip(
                            times.loc[bad, column],
                            previous_name.loc[bad, column],
                            previous.loc[bad, column],
                            strict=True,
                        )
                    ],
                )
            )
    if "response_time_s" in trials:
        negative = trials["response_time_s"] < 0
        if negative.any():
            rows.append(
                trials.loc[negative, TRIAL_KEYS].assign(
                    check="negative response_time_s",
                    detail=[
                        f"response_time_s = {v:.3f} s"
                        for v in trials.loc[negative, "response_time_s"]
                    ],
                )
            )
    if steps is not None and steps.num_rows and "t" in steps.column_names:
        rows.append(_step_time_violations(steps))
    if not rows:
        return pd.DataFrame(columns=VIOLATION_COLUMNS)
    return pd.concat(rows, ignore_index=True)[VIOLATION_COLUMNS]


def _step_time_violations(steps: pa.Table) -> pd.DataFrame:
    """Attempts whose steps, in step order, have a ``t`` smaller than the step before."""
    frame = steps.select([*TRIAL_KEYS, "step", "t"]).to_pandas()
    frame = frame.sort_values([*TRIAL_KEYS, "step"], kind="stable")
    same = (frame[TRIAL_KEYS].shift() == frame[TRIAL_KEYS]).all(axis=1).to_numpy()
    backwards = same & (np.diff(frame["t"].to_numpy(float), prepend=np.nan) < 0)
    bad = frame[backwards]
    if bad.empty:
        return pd.DataFrame(columns=VIOLATION_COLUMNS)
    first = bad.groupby(TRIAL_KEYS, sort=True).agg(step=("step", "first"), n=("step", "size"))
    first = first.reset_index()
    return first[TRIAL_KEYS].assign(
        check="step t runs backwards",
        detail=[f"{n} step(s), first at step {s}" for s, n in first[["step", "n"]].to_numpy()],
    )


def violation_notes(violations: pd.DataFrame) -> list[str]:
    """One note per kind of violation: how many trials, and the first one."""
    notes = []
    for check, rows in violations.groupby("check", sort=True):
        first = rows.iloc[0]
        notes.append(
            f"timestamps: {len(rows)} trial(s) with {check} (first: {first['participant']} "
            f"{first['phase']} trial {first['trial_index']} attempt {first['attempt']}: "
            f"{first['detail']}); analysed as recorded, every one in timestamp_checks.csv"
        )
    return notes
