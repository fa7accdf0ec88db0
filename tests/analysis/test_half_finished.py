"""``xvr analyze`` and ``xvr power`` on a study stopped part-way (a participant killed at trial 20).

Before: pingouin's "At least two raters/subjects are required" (Cronbach's alpha of one
block) stopped both commands with a traceback, and two complete participants made the
ηp² interval's search fail on an F of 10^14.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from analysis.synthetic import write_synthetic_study
from study.cli import main

NAN = re.compile(r"\bnan\b")
"""A NaN printed as text (the word, not the letters of "Provenance")."""

pytestmark = pytest.mark.slow

STOPPED_AT = 20
"""The study trial the stopped participant was killed at (in block 2 of 12 trials)."""


def _stop(folder: Path) -> None:
    """Cut a recorded participant as a crash at trial 20 leaves it: block 1 answered, no more."""
    trials = pq.read_table(folder / "trials.parquet")
    keep = pc.or_(pc.equal(trials["phase"], "training"), pc.less(trials["trial_index"], STOPPED_AT))
    pq.write_table(trials.filter(keep), folder / "trials.parquet")
    steps = pq.read_table(folder / "steps.parquet")
    pq.write_table(
        steps.filter(pc.less(steps["trial_index"], STOPPED_AT)), folder / "steps.parquet"
    )
    answers = pq.read_table(folder / "questionnaire.parquet")
    first = pa.array([1], answers["block"].type)
    pq.write_table(
        answers.filter(pc.is_in(answers["block"], value_set=first)),
        folder / "questionnaire.parquet",
    )
    freeform = pq.read_table(folder / "freeform.parquet")
    pq.write_table(freeform.slice(0, 0), folder / "freeform.parquet")
    session = json.loads((folder / "session.json").read_text(encoding="utf-8"))
    (folder / "session.json").write_text(json.dumps({**session, "status": "in_progress"}))


def _study(tmp_path: Path, complete: int, stopped: int) -> Path:
    study = write_synthetic_study(tmp_path / "raw", complete + stopped, seed=3)
    for folder in sorted(study.iterdir())[complete:]:
        _stop(folder)
    return study


def _analyze(study: Path, out: Path, *extra: str) -> tuple[str, str]:
    return main(["analyze", str(study), "--out", str(out), "--quiet", *extra])


def test_one_stopped_participant_gets_everything_that_needs_no_second_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study, out = _study(tmp_path, 0, 1), tmp_path / "out"
    assert _analyze(study, out) == 0
    printed = capsys.readouterr()
    assert "Traceback" not in printed.err
    assert "ranking ANOVA not run (0 complete participant(s), needs 2)" in printed.out
    assert "P001: session in progress" in printed.err
    assert (
        "Cronbach's α of SIPA not computed: it needs at least 2 answered questionnaire "
        "blocks; the analysed participants have 1" in printed.err
    )
    assert (
        "left out with it: its Holm-adjusted p, simple effects and the trial-level "
        "mixed model" in printed.err
    )
    scores = pd.read_csv(out / "trial_scores.csv")
    assert scores["trial_index"].max() < STOPPED_AT and scores["block"].nunique() == 2
    described = pd.read_csv(out / "descriptives_ranking.csv").set_index("condition")
    assert sorted(described["n"]) == [0, 0, 1, 1]
    results = (out / "results.md").read_text(encoding="utf-8")
    assert "was not computed: it needs at least 2 answered blocks" in results
    assert not NAN.search(results)
    for figure in ("ranking", "survey", "attribution_distribution"):
        assert (out / "figures" / f"{figure}.png").stat().st_size > 0
    assert (out / "report.pdf").stat().st_size > 0

    assert main(["power", str(study), "--out", str(tmp_path / "p"), "--quiet"]) == 2
    refused = capsys.readouterr().err.strip()
    assert refused == (
        "xvr power: error: tau of immersive-xai: 0 participant(s) with every condition; power "
        "needs at least 2, as the rmANOVA does; give planned effect sizes instead: --means "
        "NONE XAI LIDAR BOTH --sd SD (and --r R, default 0.5)"
    )


def test_one_complete_and_one_stopped_participant(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study, out = _study(tmp_path, 1, 1), tmp_path / "out"
    assert _analyze(study, out, "--no-report") == 0
    printed = capsys.readouterr()
    assert "ranking ANOVA not run (1 complete participant(s), needs 2)" in printed.out
    assert "P002 lacks Lidar, XAI+Lidar" in printed.err or "P002 lacks" in printed.err
    reliability = pd.read_csv(out / "reliability.csv").set_index("condition")
    assert reliability.loc["all", "alpha"] == reliability.loc["all", "alpha"]  # 5 blocks: computed
    assert not NAN.search((out / "results.md").read_text(encoding="utf-8"))
    for dv in ("tau", "SIPA"):
        args = ["power", str(study), "--dv", dv, "--out", str(tmp_path / "p"), "--quiet"]
        assert main(args) == 2
        refused = capsys.readouterr().err
        assert "1 participant(s) with every condition; power needs at least 2" in refused
        assert "--means NONE XAI LIDAR BOTH --sd SD" in refused


def test_two_complete_participants_get_every_statistic_and_a_power_estimate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study, out = _study(tmp_path, 2, 0), tmp_path / "out"
    assert _analyze(study, out, "--no-report") == 0
    printed = capsys.readouterr()
    assert "N = 2 in the ranking ANOVA (error df 1)" in printed.out
    assert "Warning" not in printed.err and "Traceback" not in printed.err
    table = pd.read_csv(out / "table2_questionnaire_anova_extended.csv")
    assert table[["np2_ci90_low", "np2_ci90_high"]].notna().all().all()
    assert not NAN.search((out / "results.md").read_text(encoding="utf-8"))
    args = ["power", str(study), "--simulations", "0", "--out", str(tmp_path / "p"), "--quiet"]
    assert main(args) == 0
    assert "effect sizes: tau of immersive-xai (N = 2)" in capsys.readouterr().out
    power = pd.read_csv(tmp_path / "p" / "power.csv")
    assert power["power"].notna().all()
