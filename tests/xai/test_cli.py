"""``xvr xai figures`` end to end on a tiny run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from study.cli import main


@pytest.mark.slow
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


@pytest.mark.slow
def test_figures_command_drives_the_study_scenarios(tmp_path: Path) -> None:
    out = tmp_path / "xai"
    code = main(
        ["xai", "figures", "--random-actor", "--scenarios", "--steps", "2", "--examples", "1",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drives"] == 48 and summary["worlds"].startswith("study scenarios")


@pytest.mark.slow
def test_stability_command_writes_table_summary_and_plot(tmp_path: Path, capsys) -> None:
    out = tmp_path / "stability"
    code = main(
        ["xai", "stability", "--random-actor", "--only", "T1", "S01", "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    report = json.loads((out / "stability.json").read_text())
    assert [row["scenario"] for row in report["scenarios"]] == ["T1", "S01"]
    assert report["grid"] == {
        "position_m": 0.02, "yaw_deg": 2.0, "halt_offsets": 26, "start_offsets": 6
    }  # fmt: skip
    radii = [row["radius"] for row in report["scenarios"]]
    assert all(r in [k / 4 for k in range(21)] for r in radii)
    assert report["radius"].startswith("stability radius (cm and deg) of 2 scenarios")
    summary = report["summary"]
    assert summary["scenarios"] == 2 and summary["halt_perturbations"] == 52
    assert 0 <= summary["halt_ranking_changed"] <= 1
    assert summary["halt_all_kept"] + summary["halt_affected"] == 2
    assert (out / "stability.csv").read_text().count("\n") == 3
    assert (out / "stability.png").stat().st_size > 1000
    printed = capsys.readouterr().out
    assert "halt pose moved by 26 grid points" in printed and report["radius"] in printed


def test_stability_command_refuses_bad_grids_and_unknown_ids(capsys) -> None:
    assert main(["xai", "stability", "--random-actor", "--position-cm", "-1"]) == 2
    assert "--position-cm/--yaw-deg" in capsys.readouterr().err
    assert main(["xai", "stability", "--random-actor", "--only", "S99"]) == 2
    assert "no scenario ['S99']" in capsys.readouterr().err


@pytest.mark.slow
def test_methods_command_compares_the_three_methods(tmp_path: Path) -> None:
    out = tmp_path / "methods"
    assert main(["xai", "methods", "--random-actor", "--only", "T1", "--out", str(out)]) == 0
    report = json.loads((out / "methods.json").read_text())
    assert list(report["summaries"]) == ["vanilla_gradient", "smoothgrad", "integrated_gradients"]
    assert report["settings"]["smoothgrad"]["samples"] == 16
    assert len(report["agreement"]) == 3
    assert "| smoothgrad |" in (out / "methods.md").read_text()
    assert (out / "methods.png").stat().st_size > 1000
