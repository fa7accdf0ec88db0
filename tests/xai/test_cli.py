"""``xvr xai figures`` end to end on a tiny run."""

from __future__ import annotations

import json
from pathlib import Path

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
    assert summary["episodes"] == 3 and 3 <= summary["states"] <= 12
    assert summary["policy"] == "random (untrained)"


def test_figures_command_reports_bad_input_in_one_line(tmp_path: Path, capsys) -> None:
    assert main(["xai", "figures", "--random-actor", "--episodes", "0"]) == 2
    assert "--episodes must be at least 1" in capsys.readouterr().err
    assert main(["xai", "figures", "--policy", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "not found" in capsys.readouterr().err
