"""``xvr xai figures`` end to end on a tiny run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from study.cli import main


def test_figures_command_writes_figures_arrays_and_summary(tmp_path: Path) -> None:
    out = tmp_path / "xai"
    code = main(
        ["xai", "figures", "--random-actor", "--episodes", "3", "--steps", "4",
         "--examples", "2", "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    for stem in ("attribution_distribution", "example_scenes"):
        for suffix in ("png", "pdf"):
            assert (out / f"{stem}.{suffix}").stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drives"] == 3 and 3 <= summary["states"] <= 12
    assert summary["policy"] == "random (untrained)"


def test_figures_command_reports_bad_input_in_one_line(tmp_path: Path, capsys) -> None:
    assert main(["xai", "figures", "--random-actor", "--episodes", "0"]) == 2
    assert "--episodes must be at least 1" in capsys.readouterr().err
    assert main(["xai", "figures", "--policy", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "not found" in capsys.readouterr().err


def test_figures_command_drives_the_study_scenarios(tmp_path: Path) -> None:
    from study.design import DEFAULT_SCENARIOS_PATH

    if not DEFAULT_SCENARIOS_PATH.is_file():
        pytest.skip(f"no scenario file at {DEFAULT_SCENARIOS_PATH} yet")
    out = tmp_path / "xai"
    code = main(
        ["xai", "figures", "--random-actor", "--scenarios", "--steps", "2", "--examples", "1",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drives"] == 48 and summary["worlds"].startswith("study scenarios")
