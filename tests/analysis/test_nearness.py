"""Participants beside the nearness heuristic, and a recording made before the set changed.

``tests/fixtures/recordings/scenarios-v2/P001`` is one simulated participant recorded
by ``xvr simulate --participants 2 --seed 0`` with the software and shipped scenario
file (schema version 2, the 1 cm / 1 deg gate) of the commit before the stability
radius; ``scenarios-v2-trial_scores.csv`` is what ``xvr analyze`` of that software
wrote for it. The shipped set has changed since: the analysis must find the set the
session recorded by its hash (the archive) and give the same numbers.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import kendalltau

from analysis.nearness import NEARNESS_FILE, beside_participants, nearness_markdown
from study.cli import main
from study.design.archive import ARCHIVE_DIR, file_hash, scenario_file_for
from study.design.scenario_file import DEFAULT_SCENARIOS_PATH, load_scenarios
from study.nav.geometry import ObstacleArrays, clearance

FIXTURES = Path(__file__).parents[1] / "fixtures" / "recordings"
RECORDING = FIXTURES / "scenarios-v2"
BEFORE = FIXTURES / "scenarios-v2-trial_scores.csv"


@pytest.fixture(scope="module")
def analysed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("out")
    study = tmp_path_factory.mktemp("raw") / "scenarios-v2"
    shutil.copytree(RECORDING, study)
    assert main(["analyze", str(study), "--out", str(out), "--quiet"]) == 0
    return out


def recorded_hash() -> str:
    return str(json.loads((RECORDING / "P001" / "session.json").read_text())["scenario_set_hash"])


def test_the_recording_names_an_archived_set_that_is_not_the_shipped_one() -> None:
    recorded = recorded_hash()
    assert recorded != file_hash(DEFAULT_SCENARIOS_PATH)
    path = scenario_file_for(recorded)
    assert path == ARCHIVE_DIR / f"{recorded.removeprefix('sha256:')}.json"
    assert json.loads(path.read_text())["schema_version"] == 2
    assert scenario_file_for("sha256:" + "0" * 64) is None


@pytest.mark.slow
def test_a_recording_from_before_the_change_keeps_its_tau_and_ground_truth(
    analysed: Path,
) -> None:
    before = pd.read_csv(BEFORE)
    now = pd.read_csv(analysed / "trial_scores.csv")
    assert len(now) == 48  # the study trials (the 2 training trials are excluded)
    pd.testing.assert_frame_equal(now, before)


@pytest.mark.slow
def test_the_heuristic_is_scored_on_the_recorded_trials_with_the_recorded_set(
    analysed: Path,
) -> None:
    """Rechecked from the archived file's geometry, the drive and scipy's tau."""
    archived = load_scenarios(scenario_file_for(recorded_hash()) or "")
    trials = pd.read_csv(analysed / "trial_scores.csv", keep_default_na=False, na_values=[""])
    trials = trials[trials["scenario_id"].str.startswith("S")]
    expected: dict[str, dict[str, list[float]]] = {}
    for trial in trials.itertuples():
        scenario = archived.by_id(trial.scenario_id)
        singles = [ObstacleArrays.from_obstacles((o,)) for o in scenario.scene.obstacles]
        halt = scenario.expected.halt_pose
        near_path = [min(clearance(a, p.x, p.y) for p in scenario.expected.path) for a in singles]
        near_halt = [clearance(a, halt.x, halt.y) for a in singles]
        importance = [float(v) for v in trial.importance.split()]
        cell = expected.setdefault(trial.condition, {"path": [], "halt": [], "tau": []})
        for name, distance in (("path", near_path), ("halt", near_halt)):
            cell[name].append(kendalltau(importance, -np.asarray(distance)).statistic)
        cell["tau"].append(trial.tau)
    table = pd.read_csv(analysed / NEARNESS_FILE, keep_default_na=False, na_values=[""])
    table = table.set_index("condition")
    assert list(table.index) == ["None", "XAI", "Lidar", "XAI+Lidar"]
    for condition, cell in expected.items():
        row = table.loc[condition]
        assert row["trials"] == len(cell["tau"]) == 12 and row["participants"] == 1
        assert row["tau"] == pytest.approx(np.mean(cell["tau"]))
        for name in ("path", "halt"):
            assert row[f"{name}_tau"] == pytest.approx(np.mean(cell[name]))
            assert row[f"minus_{name}"] == pytest.approx(np.mean(cell["tau"]) - np.mean(cell[name]))
            assert row[f"beat_{name}"] == int(np.mean(cell["tau"]) > np.mean(cell[name]))
    results = (analysed / "results.md").read_text(encoding="utf-8")
    assert "## Participants and the nearness heuristic" in results
    assert nearness_markdown(table.reset_index()) in results
    assert (analysed / "report.pdf").stat().st_size > 10_000


def test_the_paired_difference_interval_is_scipys_t_interval() -> None:
    rng = np.random.default_rng(4)
    n = 9
    per_trial = pd.DataFrame(
        {
            "participant": np.repeat([f"P{i}" for i in range(n)], 4),
            "condition": np.tile(["A", "A", "B", "B"], n),
            "tau": rng.uniform(-1, 1, 4 * n),
            "path_tau": rng.uniform(-1, 1, 4 * n),
            "halt_tau": rng.uniform(-1, 1, 4 * n),
        }
    )
    table = beside_participants(per_trial, ["B", "A"]).set_index("condition")
    assert list(table.index) == ["B", "A"]
    cells = per_trial.groupby(["condition", "participant"]).mean(numeric_only=True)
    for condition in ("A", "B"):
        difference = (cells.loc[condition, "tau"] - cells.loc[condition, "halt_tau"]).to_numpy()
        from scipy import stats

        low, high = stats.t.interval(
            0.95, n - 1, loc=difference.mean(), scale=stats.sem(difference)
        )
        row = table.loc[condition]
        assert (row["minus_halt_ci_low"], row["minus_halt_ci_high"]) == pytest.approx((low, high))
        assert row["beat_halt"] == int((difference > 0).sum())
        assert row["tau"] == pytest.approx(cells.loc[condition, "tau"].mean())


@pytest.mark.slow
def test_a_session_whose_set_is_not_at_hand_is_left_out_with_a_note(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "raw" / "unknown"
    shutil.copytree(RECORDING, study)
    session = study / "P001" / "session.json"
    data = json.loads(session.read_text())
    data["scenario_set_hash"] = "sha256:" + "1" * 64
    session.write_text(json.dumps(data, indent=2))
    out = tmp_path / "out"
    assert main(["analyze", str(study), "--out", str(out), "--quiet", "--no-report"]) == 0
    assert not (out / NEARNESS_FILE).exists()
    printed = "".join(capsys.readouterr())  # the summary on stdout, the notes on stderr
    assert "48 trial(s) left out, their session's scenario set is not at hand" in printed
    assert f"scenario set sha256:{'1' * 64} (recorded by 1 session(s)) is not in" in printed
    notes = (out / "results.md").read_text(encoding="utf-8")
    assert "pass the file they were recorded with as --scenarios" in notes
    # a file the user names is found by its hash, whatever its name and wherever it is
    named = tmp_path / "mine.json"
    archived = scenario_file_for(recorded_hash())
    assert archived is not None
    named.write_text(json.dumps(json.loads(archived.read_text())))  # other bytes, other hash
    data["scenario_set_hash"] = file_hash(named)
    session.write_text(json.dumps(data, indent=2))
    again = tmp_path / "again"
    args = ["analyze", str(study), "--out", str(again), "--quiet", "--no-report"]
    assert main([*args, "--scenarios", str(named)]) == 0
    assert (again / NEARNESS_FILE).exists()
