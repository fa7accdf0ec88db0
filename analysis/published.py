"""The paper's published values (its Experimental Evaluation, Tables I and II), for comparison only.

:func:`comparison` lines them up with a study's results; nothing in the
analysis depends on them.
"""

from __future__ import annotations

import pandas as pd

from analysis.pipeline import Results

PUBLISHED_F: dict[tuple[str, str], float] = {
    ("tau", "XAI"): 15.20,
    ("tau", "Lidar"): 0.20,
    ("tau", "XAI × Lidar"): 0.92,
    ("SIPA", "XAI"): 5.39,
    ("SIPA", "Lidar"): 4.43,
    ("SIPA", "XAI × Lidar"): 6.90,
    ("Q7", "XAI"): 1.62,
    ("Q7", "Lidar"): 1.72,
    ("Q7", "XAI × Lidar"): 0.80,
    ("Q8", "XAI"): 3.86,
    ("Q8", "Lidar"): 22.77,
    ("Q8", "XAI × Lidar"): 3.26,
}
"""F(1, 23) of each effect in the paper's Tables I and II."""

PUBLISHED_TAU_BY_XAI = {True: (0.52, 0.11), False: (0.42, 0.12)}
"""Kendall's tau with and without XAI: (M, SD)."""

PUBLISHED_SIPA = {
    "None": (4.6, 1.4),
    "XAI": (5.5, 1.0),
    "Lidar": (5.5, 1.0),
    "XAI+Lidar": (5.6, 1.0),
}
"""SIPA score per condition: (M, SD)."""


def comparison(results: Results) -> pd.DataFrame:
    """Rows: quantity, published, this study (F of every effect, tau by XAI, SIPA by condition)."""
    anovas = [results.ranking_anova, *results.questionnaire_anovas]
    f_values = {
        (a.dv, str(effect)): float(f)
        for a in anovas
        for effect, f in zip(a.table["effect"].tolist(), a.table["F"].tolist(), strict=True)
    }
    rows = [
        (f"{dv}: F of {effect}", published, f_values[(dv, effect)])
        for (dv, effect), published in PUBLISHED_F.items()
        if (dv, effect) in f_values
    ]
    by_xai = {
        bool(level): (float(m), float(sd))
        for level, m, sd in results.ranking_by_xai[["level", "M", "SD"]].to_numpy().tolist()
    }
    for level, (m, sd) in PUBLISHED_TAU_BY_XAI.items():
        if level in by_xai:
            label = "with" if level else "without"
            rows += [
                (f"tau {label} XAI: M", m, by_xai[level][0]),
                (f"tau {label} XAI: SD", sd, by_xai[level][1]),
            ]
    q = results.questionnaire_by_condition
    sipa = {
        str(condition): float(m)
        for condition, m in q.loc[q["measure"].str.endswith(": SIPA"), ["condition", "M"]]
        .to_numpy()
        .tolist()
    }
    rows += [(f"SIPA {c}: M", m, sipa[c]) for c, (m, _) in PUBLISHED_SIPA.items() if c in sipa]
    return pd.DataFrame(rows, columns=["quantity", "published", "this study"])
