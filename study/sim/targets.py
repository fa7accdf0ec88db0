"""The paper's numbers the simulated participants are fitted to, by (measure, effect).

For every effect of the paper's Tables I and II its F(1, 23) and the
standardised contrast ``dz = sign sqrt(F / N)`` (a 1-df within effect's F is the
paired t squared), and the means and SDs its text gives. The analysis keeps
its own copy (``analysis.published``, which a test compares): the study
package does not import the analysis.
"""

from __future__ import annotations

import math

import pandas as pd
from scipy import stats

PAPER_N = 24
PAPER_F: dict[tuple[str, str], float] = {
    ("tau", "XAI"): 15.20,
    ("tau", "Lidar"): 0.20,
    ("tau", "XAI × Lidar"): 0.92,
    ("sipa", "XAI"): 5.39,
    ("sipa", "Lidar"): 4.43,
    ("sipa", "XAI × Lidar"): 6.90,
    ("q7", "XAI"): 1.62,
    ("q7", "Lidar"): 1.72,
    ("q7", "XAI × Lidar"): 0.80,
    ("q8", "XAI"): 3.86,
    ("q8", "Lidar"): 22.77,
    ("q8", "XAI × Lidar"): 3.26,
}
"""F(1, 23) of the paper's Tables I and II (the same as ``analysis.published.PUBLISHED_F``,
which a test checks; the study package does not import the analysis)."""

PAPER_SIGNIFICANT = {key: f > stats.f.isf(0.05, 1, PAPER_N - 1) for key, f in PAPER_F.items()}
"""Which of the 12 effects the paper found significant at alpha = .05."""

SIGNS: dict[tuple[str, str], int] = {
    **dict.fromkeys([("tau", "XAI"), ("tau", "Lidar"), ("tau", "XAI × Lidar")], 1),
    ("sipa", "XAI"): 1,
    ("sipa", "Lidar"): 1,
    ("sipa", "XAI × Lidar"): -1,
    ("q7", "XAI"): 1,
    ("q7", "Lidar"): 1,
    ("q7", "XAI × Lidar"): -1,
    ("q8", "XAI"): 1,
    ("q8", "Lidar"): 1,
    ("q8", "XAI × Lidar"): -1,
}
"""The direction of each effect (F has none). From the paper's text where it gives one: tau
better with XAI and best with both (so lidar and the interaction positive); SIPA None 4.6,
XAI 5.5, Lidar 5.5, both 5.6 (each visualisation helps, together less than the sum: a
negative interaction); trust and plausibility higher with any visualisation (Q7) and with
lidar (Q8). Where the text is silent (Q7 and Q8's interactions, Q8's XAI effect) the
direction of SIPA's: visualisations help, together less than their sum."""

TARGETS_DZ = {key: SIGNS[key] * math.sqrt(f / PAPER_N) for key, f in PAPER_F.items()}
"""The paper's dz of each effect: ``sign sqrt(F / N)``, N = 24."""

TAU_BY_XAI = {True: (0.52, 0.11), False: (0.42, 0.12)}
"""The paper's Kendall's tau with and without XAI: (M, SD)."""

SIPA_BY_CONDITION = {
    "None": (4.6, 1.4),
    "XAI": (5.5, 1.0),
    "Lidar": (5.5, 1.0),
    "XAI+Lidar": (5.6, 1.0),
}
"""The paper's SIPA score per condition: (M, SD)."""


def by_effect(table: pd.DataFrame, column: str) -> dict[tuple[str, str], float]:
    """``column`` of an :func:`effect_table` by (measure, effect)."""
    return {
        (str(m), str(e)): float(v)
        for m, e, v in zip(table["measure"], table["effect"], table[column], strict=True)
    }
