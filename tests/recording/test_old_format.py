"""A recording of format version 1 (before the seen fractions) reads and analyses as before.

``tests/fixtures/recording_v1/`` was written by xvr at commit ae449e4 (format version 1);
``expected.json`` holds what that version's analysis computed from it (its ``made_by``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from analysis.exclusions import ExclusionPolicy
from analysis.loading import load_study
from analysis.pipeline import analyse
from study.protocol import load_protocol
from study.recording.reader import read_table
from study.recording.schema import VERSION_KEY, read_session

FIXTURE = Path(__file__).parents[1] / "fixtures" / "recording_v1"
STUDY = FIXTURE / "v1-study"


def test_the_fixture_is_of_the_old_form() -> None:
    trials = pq.read_table(STUDY / "P001" / "trials.parquet")
    assert trials.schema.metadata[VERSION_KEY] == b"1"
    assert "seen_drive_fraction" not in trials.column_names
    assert read_session(STUDY / "P001")["schema_version"] == 1


def test_old_trials_read_with_the_seen_fractions_unknown() -> None:
    trials = read_table(STUDY / "P001", "trials")
    assert trials.num_rows > 0
    assert trials.column("seen_drive_fraction").null_count == trials.num_rows
    assert trials.column("seen_hold_fraction").null_count == trials.num_rows


def test_an_old_recording_analyses_to_the_numbers_the_old_software_computed() -> None:
    expected = json.loads((FIXTURE / "expected.json").read_text(encoding="utf-8"))
    results = analyse(load_study(STUDY, with_steps=False), load_protocol(), ExclusionPolicy())
    cells = results.ranking_cells[["participant", "condition", "tau", "n_trials"]]
    assert cells.to_dict(orient="records") == expected["ranking_cells"]
    assert results.exclusions.to_dict(orient="records") == expected["exclusions"]
    anova = results.ranking_anova.table.to_dict(orient="records")
    assert len(anova) == len(expected["ranking_anova"])
    for row, old in zip(anova, expected["ranking_anova"], strict=True):
        assert row.keys() >= old.keys()
        for key, value in old.items():
            assert row[key] == (
                pytest.approx(value, rel=1e-12) if isinstance(value, float) else value
            )


def test_a_session_resumed_under_the_new_format_reads_old_and_new_parts_as_one(
    tmp_path: Path,
) -> None:
    """A version-1 file and a version-2 part in one folder: one table, old rows unknown."""
    folder = tmp_path / "P001"
    shutil.copytree(STUDY / "P001", folder)
    old = read_table(folder, "trials")
    (folder / "trials").mkdir()
    new_row = old.slice(0, 1).set_column(
        old.column_names.index("seen_drive_fraction"),
        "seen_drive_fraction",
        pa.array([0.5]),
    )
    pq.write_table(new_row, folder / "trials" / "part-9.parquet")
    both = read_table(folder, "trials")
    assert both.num_rows == old.num_rows + 1
    assert both.column("seen_drive_fraction").to_pylist()[-2:] == [None, 0.5]
