"""APA-style number formatting and results sentences.

Statistic symbols are italic, written in Markdown (``*F*``); the report turns
``*x*`` into italics too (:func:`analysis.report.markup`).

>>> format_p(0.0004), format_p(0.0304), format_p(0.657), format_p(0.0499)
('< .001', '= .030', '= .657', '= .0499')
>>> apa_f(1, 23, 15.2, 0.0004, 0.398)
'*F*(1, 23) = 15.20, *p* < .001, ηp² = .40'
>>> apa_f(1, 23, 15.2, 0.0004, 0.398, (0.15, 0.58))
'*F*(1, 23) = 15.20, *p* < .001, ηp² = .40, 90% CI [.15, .58]'
"""

from __future__ import annotations

import math

ALPHA = 0.05
"""The significance level of every test the analysis reports."""
MISSING = "–"
"""Printed for a statistic that could not be computed (an SD of one participant)."""


def number(value: float, decimals: int = 2) -> str:
    """``value`` with ``decimals``, or an en dash where it is NaN."""
    return MISSING if math.isnan(value) else f"{value:.{decimals}f}"


def no_leading_zero(value: float, decimals: int) -> str:
    """``0.40`` -> ``.40`` for statistics bounded by 1 (p, eta squared, alpha)."""
    text = f"{value:.{decimals}f}"
    if text.startswith("0."):
        return text[1:]
    if text.startswith("-0."):
        return "-" + text[2:]
    return text


def p_text(p: float, alpha: float = ALPHA) -> str:
    """p without its relation sign: ``< .001``, ``.030``, ``n/a``.

    Three decimals, except where rounding would carry a p across ``alpha``
    (.0499 would print as .050 beside "significant"): then as many decimals as
    keep it on its side (``.0499``).
    """
    if math.isnan(p):
        return "n/a"
    if p < 0.001:
        return "< .001"
    decimals = 3
    while decimals < 8 and (p < alpha) != (round(p, decimals) < alpha):
        decimals += 1
    return no_leading_zero(p, decimals)


def format_p(p: float, alpha: float = ALPHA) -> str:
    """``< .001`` below .001, else ``= .xxx`` (no leading zero; see :func:`p_text`)."""
    text = p_text(p, alpha)
    return text if text.startswith("<") else f"= {text}"


def apa_f(
    df1: int,
    df2: int,
    f: float,
    p: float,
    np2: float,
    ci: tuple[float, float] | None = None,
) -> str:
    """``*F*(1, 23) = 15.20, *p* < .001, ηp² = .40[, 90% CI [.15, .58]]``."""
    text = f"*F*({df1}, {df2}) = {f:.2f}, *p* {format_p(p)}, ηp² = {no_leading_zero(np2, 2)}"
    if ci is not None:
        text += f", 90% CI {ci_text(*ci)}"
    return text


def ci_text(low: float, high: float, decimals: int = 2, bounded: bool = True) -> str:
    """``[.15, .58]`` (no leading zero for statistics bounded by 1) or ``[0.15, 0.58]``."""
    if math.isnan(low) or math.isnan(high):
        return f"[{MISSING}]"
    if bounded:
        return f"[{no_leading_zero(low, decimals)}, {no_leading_zero(high, decimals)}]"
    return f"[{low:.{decimals}f}, {high:.{decimals}f}]"


def apa_m_sd(m: float, sd: float, decimals: int = 2) -> str:
    """``*M* = 0.52, *SD* = 0.11``."""
    return f"*M* = {number(m, decimals)}, *SD* = {number(sd, decimals)}"
