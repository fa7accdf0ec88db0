"""Integrity checks: an event log written by two runs, and timestamps that run backwards."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from analysis.checks import event_log_problems, timestamp_violations
from analysis.errors import DataError
from analysis.exclusions import ExclusionPolicy, ManualExclusion
from analysis.loading import load_study
from analysis.pipeline import analyse
from study.cli import main
from study.protocol import load_protocol
from study.recording.schema import build_table, table_file

PROTOCOL = load_protocol()


def _two_runs_log(study: str, participant: str) -> dict[str, object]:
    """What two servers recording one participant at once leave: seqs 3-5 written twice."""
    start = dt.datetime(2026, 1, 1, 9, 0, tzinfo=dt.UTC)
    begin = json.dumps({"phase": "study", "trial_index": 1, "attempt": 1})
    rows = [
        (0, "session_started", "{}"),
        (1, "trial_begin", begin),
        (2, "session_resumed", "{}"),
        (3, "trial_begin", begin),  # run A
        (3, "trial_begin", begin),  # run B, same seq, same attempt
        (4, "state", "{}"),
        (4, "state", "{}"),
        (5, "session_started", "{}"),
    ]
    return {
        "study": [study] * len(rows),
        "participant": [participant] * len(rows),
        "seq": [r[0] for r in rows],
        "t": [float(i) for i in range(len(rows))],
        "wall_time": [start + dt.timedelta(seconds=i) for i in range(len(rows))],
        "source": ["recorder"] * len(rows),
        "kind": [r[1] for r in rows],
        "payload": [r[2] for r in rows],
    }


def test_event_log_problems_names_duplicated_seqs_second_start_and_double_begin() -> None:
    log = pd.DataFrame(_two_runs_log("s", "P003"))
    log["trial"] = np.where(log["kind"] == "trial_begin", "study/1/1", "")
    problems = event_log_problems(log)
    assert list(problems) == ["P003"]
    text = problems["P003"]
    assert "2 duplicated event seq(s) (first: 3, 4)" in text
    assert "2 session_started events" in text
    assert "trial attempt(s) begun twice: study/1/1" in text


def test_one_run_with_a_resume_is_not_flagged() -> None:
    log = pd.DataFrame(
        {
            "participant": ["P001"] * 4,
            "seq": [0, 1, 2, 3],
            "kind": ["session_started", "trial_begin", "session_resumed", "trial_begin"],
            "trial": ["", "study/1/1", "", "study/1/2"],
        }
    )
    assert event_log_problems(log) == {}


@pytest.mark.slow
def test_analyze_refuses_a_folder_with_two_interleaved_runs(
    study_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = study_copy / "P003"
    columns = _two_runs_log(study_copy.name, "P003")
    pq.write_table(build_table("events", columns), folder / table_file("events"))
    with pytest.raises(DataError, match=r"P003: the event log holds more than one run") as info:
        analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    assert "--exclude P003" in str(info.value)
    assert main(["analyze", str(study_copy), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "2 duplicated event seq(s)" in capsys.readouterr().err
    # once the experimenter has checked the folder and excluded it, the rest is analysed
    policy = ExclusionPolicy(exclude_participants=(ManualExclusion("P003", "two servers"),))
    results = analyse(load_study(study_copy), PROTOCOL, policy)
    assert "P003" not in results.ranking_anova.participants


def _trials(**times: list[float | None]) -> pd.DataFrame:
    n = len(next(iter(times.values())))
    keys = {
        "participant": ["P001"] * n,
        "phase": ["study"] * n,
        "trial_index": list(range(1, n + 1)),
        "attempt": [1] * n,
    }
    return pd.DataFrame({**keys, **times}).astype({k: float for k in times})


def test_timestamps_that_run_backwards_and_negative_response_times() -> None:
    trials = _trials(
        t_shown=[10.0, 10.0, 10.0, 10.0],
        t_start=[12.0, None, 12.0, 9.0],
        t_drive_end=[15.0, 9.5, 15.0, 15.0],
        t_hold_end=[16.0, 16.0, 16.0, 16.0],
        t_confirmed=[20.0, 20.0, 15.5, 20.0],
        response_time_s=[4.0, 4.0, -0.5, 4.0],
    )
    found = timestamp_violations(trials, None)
    by_trial = {t: set(rows["check"]) for t, rows in found.groupby("trial_index")}
    assert 1 not in by_trial
    # trial 2: t_start is null, so t_drive_end is compared with t_shown
    assert by_trial[2] == {"t_drive_end before an earlier time"}
    assert "t_drive_end = 9.500 s < t_shown = 10.000 s" in found["detail"].tolist()
    assert by_trial[3] == {"t_confirmed before an earlier time", "negative response_time_s"}
    assert by_trial[4] == {"t_start before an earlier time"}


def test_step_times_must_not_run_backwards_within_an_attempt() -> None:
    steps = pa.table(
        {
            "participant": ["P001"] * 6,
            "phase": ["study"] * 6,
            "trial_index": [1, 1, 1, 2, 2, 2],
            "attempt": [1] * 6,
            "step": [0, 1, 2, 0, 1, 2],
            "t": [1.0, 1.1, 1.2, 5.0, 4.9, 5.1],
        }
    )
    found = timestamp_violations(_trials(t_shown=[0.0, 3.0]), steps)
    assert found["trial_index"].tolist() == [2]
    assert found["check"].tolist() == ["step t runs backwards"]
    assert found["detail"].tolist() == ["1 step(s), first at step 1"]


@pytest.mark.slow
def test_analyze_reports_negative_response_times_in_notes_csv_and_console(
    study_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = study_copy / "P002" / "trials.parquet"
    table = pq.read_table(path)
    column = table.column("response_time_s")
    negative = pc.multiply(column, pa.scalar(-1.0))
    table = table.set_column(
        table.schema.get_field_index("response_time_s"), "response_time_s", negative
    )
    pq.write_table(table, path)
    n_negative = int(pc.sum(pc.less(negative, 0)).as_py())
    out = tmp_path / "out"
    assert main(["analyze", str(study_copy), "--out", str(out), "--quiet", "--no-report"]) == 0
    err = capsys.readouterr().err
    assert f"timestamps: {n_negative} trial(s) with negative response_time_s" in err
    checks = pd.read_csv(out / "timestamp_checks.csv")
    assert (checks["check"] == "negative response_time_s").sum() == n_negative
    assert set(checks["participant"]) == {"P002"}
    assert f"{n_negative} trial(s) with negative response_time_s" in (out / "results.md").read_text(
        encoding="utf-8"
    )
