"""The exclusion of trials the participant did not see whole (``not_seen_whole``)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from analysis.exclusions import ExclusionPolicy, load_exclusion_policy
from analysis.loading import load_study
from analysis.pipeline import analyse
from study.protocol import load_protocol

PROTOCOL = load_protocol()
REASON = "drive or hold not seen whole: participant out of VR (dropped)"


def _mark_seen(folder: Path, participant: str, drive: list[float | None]) -> None:
    """Give the first completed study trials of ``participant`` these seen drive fractions."""
    path = folder / participant / "trials.parquet"
    table = pq.read_table(path)
    status, phase = table["status"].to_pylist(), table["phase"].to_pylist()
    rows = [
        i
        for i, (s, p) in enumerate(zip(status, phase, strict=True))
        if (s, p) == ("completed", "study")
    ]
    seen: list[float | None] = [1.0] * table.num_rows
    for row, value in zip(rows, drive, strict=False):
        seen[row] = value
    i = table.column_names.index("seen_drive_fraction")
    pq.write_table(table.set_column(i, "seen_drive_fraction", pa.array(seen, pa.float64())), path)


def test_a_trial_not_seen_whole_is_dropped_by_default_and_counted(study_copy: Path) -> None:
    before = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    _mark_seen(study_copy, "P002", [0.4, None, 0.0])
    after = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy())
    dropped = after.exclusions[after.exclusions["reason"] == REASON]
    assert dropped[["participant", "count"]].to_dict(orient="records") == [
        {"participant": "P002", "count": 2}
    ]
    assert len(after.trials) == len(before.trials) - 2
    kept = analyse(load_study(study_copy), PROTOCOL, ExclusionPolicy(not_seen_whole="keep"))
    assert len(kept.trials) == len(before.trials)
    assert REASON not in set(kept.exclusions["reason"])


def test_the_policy_file_can_keep_them(tmp_path: Path) -> None:
    policy_file = tmp_path / "exclusions.yaml"
    policy_file.write_text("not_seen_whole: keep\n", encoding="utf-8")
    assert load_exclusion_policy(policy_file).not_seen_whole == "keep"
    assert ExclusionPolicy().not_seen_whole == "exclude"
