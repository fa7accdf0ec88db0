"""The distribution over seeds as text and figure (study.sim.seeds_report)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from study.sim.seeds_report import distribution_markdown, seed_figure
from study.sim.targets import PAPER_F, PAPER_SIGNIFICANT


def _distribution() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Seed 0 decides every effect as the paper did, seed 1 every one the other way."""
    rows = []
    for seed in (0, 1):
        for (measure, effect), f in PAPER_F.items():
            significant = PAPER_SIGNIFICANT[(measure, effect)] == (seed == 0)
            rows.append(
                {"seed": seed, "measure": measure, "effect": effect, "dz": 0.1 + seed,
                 "F": f + seed, "p": 0.01 if significant else 0.5,
                 "matches": seed == 0}
            )  # fmt: skip
    distribution = pd.DataFrame(rows)
    pooled = distribution.groupby(["measure", "effect"], sort=False, as_index=False)["dz"].mean()
    return distribution, pooled


def test_the_markdown_counts_each_seeds_matches_and_each_effects_significant_seeds() -> None:
    distribution, pooled = _distribution()
    text = distribution_markdown(distribution, pooled)
    assert "Per effect over 2 seeds" in text
    assert "12 at 1 seed, 0 at 1 seed; median 6." in text
    assert "| matches | 12 | 0 |" in text
    tau_xai = next(line for line in text.splitlines() if line.startswith("| tau | XAI |"))
    # paper dz 0.80, pooled 0.60, dz median 0.60 (0.10 to 1.10), F 15.20 / 15.70, 1 of 2 significant
    assert tau_xai == (
        "| tau | XAI | 0.80 | 0.60 | 0.60 (0.10 to 1.10) | 15.20 | 15.70 (15.20-16.20) | "
        "1 of 2 | yes |"
    )


def test_the_figure_is_written_as_pdf_and_png(tmp_path: Path) -> None:
    distribution, pooled = _distribution()
    paths = seed_figure(distribution, pooled, tmp_path / "seeds")
    assert [p.name for p in paths] == ["seeds.pdf", "seeds.png"]
    assert paths[1].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert paths[0].read_bytes()[:5] == b"%PDF-"


@pytest.mark.slow
def test_the_distribution_splits_the_pooled_studies_by_seed() -> None:
    """Pooling two seeds and splitting them gives each seed's own study, and its matches."""
    from study.sim.calibrate import default_study, effect_table, pooled_cells, seed_distribution
    from study.sim.participant import load_model

    model, planned = load_model(), default_study()
    distribution = seed_distribution(pooled_cells(model, planned, [3, 4]))
    assert sorted(distribution["seed"].unique()) == [3, 4]
    for seed in (3, 4):
        alone = effect_table(pooled_cells(model, planned, [seed]))
        ours = distribution[distribution["seed"] == seed].reset_index(drop=True)
        pd.testing.assert_frame_equal(ours[list(alone.columns)], alone)
        significant = ours["p"] < 0.05
        paper = [
            PAPER_SIGNIFICANT[(m, e)] for m, e in zip(ours["measure"], ours["effect"], strict=True)
        ]
        assert list(ours["matches"]) == list(significant == pd.Series(paper))
