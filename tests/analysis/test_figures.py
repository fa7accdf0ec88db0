"""The condition figures: participants' lines, within-subject CIs, Likert words, the mark."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.container import ErrorbarContainer
from pypdf import PdfReader

from analysis.figures import ranking_figure, save_figure, survey_figure
from analysis.intervals import morey_ci
from study.protocol import load_protocol

CONDITIONS = ("None", "XAI", "Lidar", "XAI+Lidar")


def _cells() -> pd.DataFrame:
    rng = np.random.default_rng(5)
    level = rng.normal(0.4, 0.15, 6)
    rows = [
        {"participant": f"P{p + 1:03d}", "condition": c, "tau": level[p] + 0.1 * k}
        for p in range(6)
        for k, c in enumerate(CONDITIONS)
    ]
    return pd.DataFrame(rows)


def test_the_ranking_figure_joins_each_participant_and_draws_morey_cis() -> None:
    cells = _cells()
    fig = ranking_figure(cells, CONDITIONS)
    ax = fig.axes[0]
    grey = [line for line in ax.lines if line.get_color() == "0.55"]
    assert len(grey) == 6  # one line per participant
    (bars,) = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    segments = bars.lines[2][0].get_segments()
    wide = cells.pivot(index="participant", columns="condition", values="tau")[list(CONDITIONS)]
    means, half = morey_ci(wide.to_numpy())
    np.testing.assert_allclose([s[:, 1].min() for s in segments], means - half)
    np.testing.assert_allclose([s[:, 1].max() for s in segments], means + half)


def test_the_survey_figure_spells_the_likert_labels_out() -> None:
    protocol = load_protocol()
    answers = pd.DataFrame(
        [
            {"participant": f"P00{p}", "condition": c, "item": item, "answer": float(p + k)}
            for p in range(1, 4)
            for k, c in enumerate(CONDITIONS)
            for item in ("Q1", "Q2")
        ]
    )
    fig = survey_figure(answers, CONDITIONS, protocol.questionnaire.scale, ("Q2",))
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels[0] == "1 = totally disagree" and labels[-1] == "7 = totally agree"
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["Q1", "Q2 (r)"]


def test_a_marked_figure_carries_simulated_data_in_its_pdf(tmp_path: Path) -> None:
    figure = ranking_figure(_cells(), CONDITIONS)
    pdf, png = save_figure(figure, tmp_path / "r", mark="SIMULATED DATA")
    assert "SIMULATED DATA" in PdfReader(pdf).pages[0].extract_text()
    assert png.stat().st_size > 0
    unmarked, _ = save_figure(ranking_figure(_cells(), CONDITIONS), tmp_path / "u")
    assert "SIMULATED" not in PdfReader(unmarked).pages[0].extract_text()


def test_a_ci_reaching_past_the_scale_is_cut_at_its_end_and_every_answer_is_a_point() -> None:
    protocol = load_protocol()
    top = [[5.0, 5.0, 6.0, 7.0], [4.0, 5.0, 5.0, 7.0], [5.0, 6.0, 6.0, 5.0], [6.0, 6.0, 7.0, 7.0]]
    answers = pd.DataFrame(
        [
            {"participant": f"P00{p}", "condition": c, "item": "Q1", "answer": top[p][k]}
            for p in range(4)
            for k, c in enumerate(CONDITIONS)
        ]
    )
    means, half = morey_ci(top)
    assert (means + half)[3] > 7  # unclipped, the last condition's CI passes "totally agree"
    ax = survey_figure(answers, CONDITIONS, protocol.questionnaire.scale, ()).axes[0]
    (bars,) = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    segments = bars.lines[2][0].get_segments()
    np.testing.assert_allclose([s[:, 1].max() for s in segments], np.minimum(means + half, 7))
    np.testing.assert_allclose([s[:, 1].min() for s in segments], means - half)
    participants = [line for line in ax.lines if line.get_color() == "0.55"]
    assert len(participants) == 4 and all(line.get_marker() == "o" for line in participants)
    x = np.array([line.get_xdata() for line in participants])
    assert len({round(v, 6) for v in x[:, 0]}) == 4  # spread apart: equal answers do not hide
