"""What ran a study's sessions: SIMULATED DATA, client counts, hashes, resumes."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from analysis.errors import DataError
from analysis.exclusions import ExclusionPolicy
from analysis.loading import load_study
from analysis.pipeline import analyse
from analysis.provenance import (
    SIMULATED_MARK,
    provenance_rows,
    resumed_text,
    simulated_label,
    simulated_notice,
)
from study.protocol import load_protocol

GOLDEN = Path(__file__).parent / "golden" / "synthetic"


def _sessions(*clients: str) -> pd.DataFrame:
    return pd.DataFrame(
        {"participant": [f"P{i + 1:03d}" for i in range(len(clients))], "clients": clients}
    )


def test_a_study_of_virtual_headsets_says_so() -> None:
    notice = simulated_notice(_sessions("sim", "sim"))
    assert notice == (
        "SIMULATED DATA: all 2 sessions were run by virtual headsets (simulated "
        "participants, not people)."
    )
    assert simulated_label(_sessions("sim", "sim")) == SIMULATED_MARK


def test_a_mix_says_how_many_of_each() -> None:
    notice = simulated_notice(_sessions("sim", "xr", "xr", "desktop", "sim", "sim"))
    assert notice is not None and notice.startswith(SIMULATED_MARK)
    assert "3 of the 6 sessions were run by virtual headsets" in notice
    assert "2 by the WebXR client in XR" in notice
    assert "1 by the web client in desktop mode" in notice


def test_a_session_two_clients_ran_counts_as_simulated_and_names_both() -> None:
    notice = simulated_notice(_sessions("sim + xr", "xr"))
    assert notice is not None
    assert "virtual headsets (simulated participants, not people) and the WebXR client" in notice


def test_people_and_unrecorded_clients_are_not_marked() -> None:
    assert simulated_notice(_sessions("xr", "desktop")) is None
    assert simulated_notice(_sessions("", "")) is None
    assert simulated_label(pd.DataFrame({"participant": ["P001"]})) is None


def test_provenance_names_versions_hashes_dates_and_resumes() -> None:
    sessions = _sessions("xr", "xr").assign(
        xvr_version=["0.1.0", "0.1.0"],
        protocol_hash=["sha256:aa", "sha256:bb"],
        scenario_set_hash=["sha256:cc", "sha256:cc"],
        policy_hash=["sha256:dd", "sha256:dd"],
        started_at=["2026-01-02T09:00:00Z", "2026-01-01T09:00:00Z"],
        ended_at=["2026-01-02T10:00:00Z", None],
        resumed_at=["", "2026-01-01T09:30:00Z"],
        connections=[1, 3],
    )
    rows = dict(provenance_rows(sessions, analysed_by="9.9", analysed_at="2026-02-01"))
    assert rows["analysed by"] == "xvr 9.9, 2026-02-01"
    assert rows["recorded by"] == "xvr 0.1.0 (all 2 sessions)"
    assert rows["protocol hash"] == "sha256:aa (1 session); sha256:bb (1 session)"
    assert rows["scenario set hash"] == "sha256:cc (all 2 sessions)"
    assert rows["recorded"] == "2026-01-01T09:00:00Z to 2026-01-02T10:00:00Z"
    assert rows["resumed sessions"] == "P002 (resumed 2026-01-01T09:30:00Z)"
    assert rows["reconnections"] == "P002 (3 connections)"
    assert rows["clients"] == "2 sessions: 2 by the WebXR client in XR"


@pytest.mark.slow
def test_a_recording_made_before_clients_were_noted_loads_and_gives_the_same_numbers(
    study_copy: Path,
) -> None:
    """session.json without ``headsets`` and ``resumed_at`` (as recorded before xvr
    noted them): it loads, is not marked simulated, and Table I is the pinned one."""
    for path in sorted(study_copy.glob("P*/session.json")):
        session = json.loads(path.read_text(encoding="utf-8"))
        assert session.pop("headsets")[0]["client"]["mode"] == "sim"
        session.pop("resumed_at")
        path.write_text(json.dumps(session), encoding="utf-8")
    data = load_study(study_copy, with_steps=False)
    assert set(data.sessions["clients"]) == {""}
    assert simulated_notice(data.sessions) is None
    assert resumed_text(data.sessions) == "none"
    rows = dict(provenance_rows(data.sessions, analysed_by="0"))
    assert rows["clients"].endswith("by a client that was not recorded (a recording made "
                                    "before xvr noted it)")  # fmt: skip
    results = analyse(data, load_protocol(), ExclusionPolicy())
    pinned = pd.read_csv(GOLDEN / "table1_ranking_anova.csv")
    pd.testing.assert_series_equal(
        results.ranking_anova.table["F"].reset_index(drop=True), pinned["F"], check_names=False
    )


def test_a_resumed_session_is_read_from_session_json(study_copy: Path) -> None:
    path = study_copy / "P002" / "session.json"
    session = json.loads(path.read_text(encoding="utf-8"))
    session["resumed_at"] = ["2026-01-01T09:20:00Z"]
    path.write_text(json.dumps(session), encoding="utf-8")
    data = load_study(study_copy, with_steps=False)
    assert resumed_text(data.sessions) == "P002 (resumed 2026-01-01T09:20:00Z)"
    assert simulated_notice(data.sessions) == (
        "SIMULATED DATA: all 8 sessions were run by virtual headsets (simulated "
        "participants, not people)."
    )


@pytest.mark.parametrize(
    ("key", "value", "says"),
    [
        ("headsets", "sim", "headsets must be a list of objects"),
        ("headsets", [{"client": {"mode": 3}}], "a headset's client must be null or an object"),
        ("resumed_at", "2026-01-01T09:20:00Z", "resumed_at must be a list of times"),
    ],
)
def test_a_mangled_headsets_or_resumed_at_is_named_not_a_traceback(
    study_copy: Path, key: str, value: object, says: str
) -> None:
    path = study_copy / "P003" / "session.json"
    session = json.loads(path.read_text(encoding="utf-8"))
    path.write_text(json.dumps({**session, key: value}), encoding="utf-8")
    with pytest.raises(DataError, match=f"P003/session.json: {says}"):
        load_study(study_copy, with_steps=False)
