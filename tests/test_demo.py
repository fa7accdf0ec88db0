"""``xvr demo``'s output folder rules: it replaces only its own earlier output."""

from __future__ import annotations

from pathlib import Path

import pytest

from study.demo import MARKER, prepare_output
from study.errors import StudyError


def test_fresh_folder_is_made_and_marked(tmp_path: Path):
    out = tmp_path / "demo"
    prepare_output(out)
    assert (out / MARKER).is_file() and len(list(out.iterdir())) == 1


def test_earlier_demo_output_is_replaced(tmp_path: Path):
    out = tmp_path / "demo"
    prepare_output(out)
    (out / "raw").mkdir()
    (out / "raw" / "old.parquet").write_text("x")
    prepare_output(out)
    assert not (out / "raw").exists()


def test_a_folder_the_demo_did_not_make_is_never_touched(tmp_path: Path):
    out = tmp_path / "recorded"
    out.mkdir()
    (out / "P001").mkdir()
    with pytest.raises(StudyError, match="was not made by xvr demo"):
        prepare_output(out)
    assert (out / "P001").is_dir()
