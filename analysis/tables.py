"""Table I and Table II as frames, CSV, LaTeX (booktabs) and Markdown.

Rows exactly as the paper's: Table I one row per effect (XAI, Lidar,
XAI x Lidar) of the ranking rmANOVA; Table II three rows per measure (SIPA,
Q7, Q8). Significant rows (p < alpha) are bold, as in the paper. The column
heads are corrected: ``df_n`` is the effect's (numerator) df, ``df_d`` the
error's (the paper's heads swap them).

The LaTeX files hold only the ``tabular`` so they can be ``\\input`` inside a
paper's own ``table`` environment; they need ``\\usepackage{booktabs}`` and,
for Table II, ``\\usepackage{multirow}``.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from analysis.anova import AnovaResult
from analysis.apa import format_p

ALPHA = 0.05


def table_one(ranking: AnovaResult) -> pd.DataFrame:
    """Table I: predictor, df_n, df_d, F, p, np2 of the ranking rmANOVA."""
    return ranking.table.rename(columns={"effect": "predictor", "df1": "df_n", "df2": "df_d"})


def table_two(anovas: Sequence[AnovaResult], labels: Sequence[str]) -> pd.DataFrame:
    """Table II: measure, predictor, df_n, df_d, F, p, np2 for each questionnaire rmANOVA."""
    frames = [table_one(a).assign(measure=label) for a, label in zip(anovas, labels, strict=True)]
    table = pd.concat(frames, ignore_index=True)
    return table[["measure", "predictor", "df_n", "df_d", "F", "p", "np2"]]


def display_cells(row: pd.Series) -> list[str]:
    """The printed cells of one row: predictor, df_n, df_d, F (2 dp), p (APA), np2 (2 dp)."""
    p = format_p(float(row["p"])).removeprefix("= ")
    return [
        str(row["predictor"]),
        str(row["df_n"]),
        str(row["df_d"]),
        f"{row['F']:.2f}",
        p,
        f"{row['np2']:.2f}",
    ]


def to_latex(table: pd.DataFrame) -> str:
    """A booktabs ``tabular`` formatted like the paper's tables (bold significant rows)."""
    grouped = "measure" in table
    head = [r"\textit{\textbf{Predictor}}", "$df_n$", "$df_d$", "$F$", "$p$", r"$\eta^2_p$"]
    spec = "rccccc"
    if grouped:
        head.insert(0, r"\textit{\textbf{Item/Scale}}")
        spec = "l" + spec
    lines = [
        r"% needs \usepackage{booktabs}" + (r" and \usepackage{multirow}" if grouped else ""),
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
        " & ".join(head) + r" \\",
        r"\midrule",
    ]
    for i, (_, row) in enumerate(table.iterrows()):
        cells = [_latex_escape(c) for c in display_cells(row)]
        cells[4] = cells[4].replace("<", "$<$")
        if row["p"] < ALPHA:
            cells = [rf"\textbf{{{c}}}" for c in cells]
        if grouped:
            first = i == 0 or table["measure"].iloc[i - 1] != row["measure"]
            size = int((table["measure"] == row["measure"]).sum())
            label = _latex_escape(str(row["measure"]))
            cells.insert(0, rf"\multirow{{{size}}}{{*}}{{{label}}}" if first else "")
            if first and i:
                lines.append(r"\midrule")
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", ""]
    return "\n".join(lines)


def to_markdown(table: pd.DataFrame) -> str:
    """A Markdown pipe table with bold significant rows."""
    grouped = "measure" in table
    head = (["Item/Scale"] if grouped else []) + ["Predictor", "df_n", "df_d", "F", "p", "ηp²"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for _, row in table.iterrows():
        cells = display_cells(row)
        if row["p"] < ALPHA:
            cells = [f"**{c}**" for c in cells]
        lines.append("| " + " | ".join(([str(row["measure"])] if grouped else []) + cells) + " |")
    return "\n".join(lines) + "\n"


def descriptives_markdown(table: pd.DataFrame, label: str, decimals: int = 2) -> str:
    """A Markdown table of M, SD (and n) per row label."""
    lines = [f"| {label} | M | SD | n |", "| --- | --- | --- | --- |"]
    key = table.columns[0]
    for _, row in table.iterrows():
        lines.append(
            f"| {row[key]} | {row['M']:.{decimals}f} | {row['SD']:.{decimals}f} | {int(row['n'])} |"
        )
    return "\n".join(lines) + "\n"


def _latex_escape(text: str) -> str:
    text = text.replace("\\", r"\textbackslash{}")
    for char in "&%$#_{}":
        text = text.replace(char, "\\" + char)
    return text.replace("×", r"\( \times \)")
