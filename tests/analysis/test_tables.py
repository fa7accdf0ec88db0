"""Table formatting (LaTeX booktabs, Markdown) and APA strings."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.multitest import multipletests

from analysis.anova import AnovaResult
from analysis.apa import format_p
from analysis.tables import extended, table_one, table_two, to_latex, to_markdown


def _result(p: list[float]) -> AnovaResult:
    table = pd.DataFrame(
        {
            "effect": ["XAI", "Lidar", "XAI × Lidar"],
            "df1": [1, 1, 1],
            "df2": [23, 23, 23],
            "F": [15.2, 0.2, 0.92],
            "p": p,
            "np2": [0.398, 0.0086, 0.038],
        }
    )
    return AnovaResult("tau", table, 24, pd.DataFrame(), 0.0)


def test_table_one_latex_has_booktabs_rules_and_bold_significant_rows() -> None:
    latex = to_latex(table_one(_result([0.0007, 0.657, 0.346])))
    lines = latex.splitlines()
    assert lines[1] == r"\begin{tabular}{rccccc}"
    assert r"\toprule" in lines and r"\midrule" in lines and r"\bottomrule" in lines
    assert (
        r"\textbf{XAI} & \textbf{1} & \textbf{23} & \textbf{15.20} & \textbf{$<$ .001} & "
        r"\textbf{.40} \\"
    ) in lines
    assert r"Lidar & 1 & 23 & 0.20 & .657 & .01 \\" in lines
    assert r"XAI \( \times \) Lidar & 1 & 23 & 0.92 & .346 & .04 \\" in lines


def test_table_two_groups_rows_by_measure_with_multirow() -> None:
    table = table_two(
        [_result([0.03, 0.046, 0.015]), _result([0.2, 0.2, 0.4])], ["Q1-6: SIPA", "Q7: Trust"]
    )
    latex = to_latex(table)
    assert latex.count(r"\multirow{3}{*}") == 2
    assert r"\multirow{3}{*}{Q1-6: SIPA} & \textbf{XAI}" in latex
    markdown = to_markdown(table)
    assert "| Q7: Trust | XAI | 1 | 23 | 15.20 | .200 | .40 |" in markdown
    assert "| Q1-6: SIPA | **XAI** |" in markdown


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="needs TeX (pdflatex) installed")
@pytest.mark.subprocess
def test_the_latex_tables_compile_in_a_document(tmp_path: Path) -> None:
    """Where TeX is installed: both tables typeset with booktabs and multirow, no error."""
    one = to_latex(table_one(_result([0.0007, 0.657, 0.346])))
    two = to_latex(table_two([_result([0.03, 0.046, 0.015])] * 2, ["Q1-6: SIPA", "Q7: Trust"]))
    (tmp_path / "doc.tex").write_text(
        "\\documentclass{article}\\usepackage{booktabs}\\usepackage{multirow}"
        f"\\begin{{document}}{one}\n{two}\n\\end{{document}}\n",
        encoding="utf-8",
    )
    build = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "doc.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert build.returncode == 0, build.stdout[-2000:]
    assert (tmp_path / "doc.pdf").stat().st_size > 1000


def test_a_report_heading_never_ends_a_page_without_its_first_table(tmp_path: Path) -> None:
    from pypdf import PdfReader

    from analysis.report import Section, build_report

    rows = [["quantity", "value"], *([f"row {i}", f"{i}.00"] for i in range(25))]
    late = Section("Late section", ("Its lead-in text.",), (("Late caption", rows, [False] * 25),))
    # 6 filler paragraphs leave room on page 1 for the heading and its text, not the table.
    for count in (6, 16):
        filler = Section("Filler", tuple(f"Paragraph {i}. " + "words " * 60 for i in range(count)))
        pdf = build_report(tmp_path / f"report{count}.pdf", "Layout", [filler, late])
        pages = [page.extract_text() for page in PdfReader(pdf).pages]
        heading_page = next(i for i, text in enumerate(pages) if "Late section" in text)
        assert "Late caption" in pages[heading_page] and "row 0" in pages[heading_page], count


def test_a_p_just_below_alpha_is_never_printed_as_050() -> None:
    assert format_p(0.0499) == "= .0499"
    assert format_p(0.04996) == "= .04996"
    assert format_p(0.0501) == "= .050"  # not significant, and .050 says so
    assert format_p(0.0496) == "= .0496"
    table = table_one(_result([0.0499, 0.657, 0.346]))
    assert "| **XAI** | **1** | **23** | **15.20** | **.0499** |" in to_markdown(table)


def test_table_heads_read_df_not_df_n() -> None:
    table = table_one(_result([0.0007, 0.657, 0.346]))
    assert list(table.columns) == ["predictor", "df", "df_error", "F", "p", "np2"]
    assert to_markdown(table).splitlines()[0] == (
        "| Predictor | *df* | *df* error | *F* | *p* | ηp² |"
    )
    latex = to_latex(table)
    assert r"$\mathit{df}$ & $\mathit{df}_{\mathrm{error}}$ & $F$ & $p$" in latex
    assert "df_n" not in latex + to_markdown(table)


def test_extended_tables_add_holm_over_the_family_and_the_np2_ci() -> None:
    results = [_result([0.03, 0.046, 0.015]), _result([0.2, 0.012, 0.4])]
    for r in results:
        r.table["np2_ci90_low"] = [0.1, 0.0, 0.02]
        r.table["np2_ci90_high"] = [0.5, 0.2, 0.3]
    table = extended(table_two(results, ["Q1-6: SIPA", "Q7: Trust"], extra=True))
    raw = [0.03, 0.046, 0.015, 0.2, 0.012, 0.4]
    np.testing.assert_allclose(table["p_holm"], multipletests(raw, method="holm")[1])
    markdown = to_markdown(table)
    assert "*p* (Holm) | ηp² 90% CI |" in markdown.splitlines()[0]
    assert "| Q1-6: SIPA | **XAI** | **1** | **23** | **15.20** | **.030** | **.40** |" in markdown
    assert "**[.10, .50]**" in markdown
    assert r"$p_{\mathrm{Holm}}$" in to_latex(table)


def test_an_anova_that_could_not_run_prints_dashes() -> None:
    missing = AnovaResult.not_run("tau", ("XAI", "Lidar"), 1, pd.DataFrame(), "1 participant")
    markdown = to_markdown(table_one(missing))
    assert "| XAI | – | – | – | – | – |" in markdown
    assert "nan" not in markdown + to_latex(table_one(missing))
