"""APA-style numbers: the one formatter of every number the report, tables and text print.

The rules (APA 7, section 6.36 and table 6.5):

- A statistic that cannot exceed 1 in absolute value (p, ηp², Cronbach's α, a
  correlation such as r or Kendall's τ and the mean of τs, a proportion) has no
  leading zero: ``.40``. One that can (F, t, z, M and SD of a Likert score, a
  mean difference, d, a model coefficient, the SD of τs) keeps it: ``0.40``.
  ``bounded=True`` asks for the first.
- p has three decimals; below .001 it is ``< .001``, above .999 ``> .999``
  (never ``1.000``); a p just below alpha gets the decimals that keep it on its
  side (``.0499``, not ``.050``).
- A value that rounds to zero has no sign (never ``-.00`` or ``-0.00``).
- A CI of a bounded scale (Likert 1 to 7, τ from -1 to 1) is clipped to it:
  pass ``limits``.
- A value that could not be computed is an en dash.

Statistic symbols are italic, written in Markdown (``*F*``); the report turns
``*x*`` into italics too (:func:`analysis.report.markup`).

>>> format_p(0.0004), format_p(0.0304), format_p(0.657), format_p(0.0499), format_p(0.9996)
('< .001', '= .030', '= .657', '= .0499', '> .999')
>>> number(0.61, bounded=True), number(4.2), number(-0.001), number(-0.004, bounded=True)
('.61', '4.20', '0.00', '.00')
>>> apa_f(1, 23, 15.2, 0.0004, 0.398)
'*F*(1, 23) = 15.20, *p* < .001, ηp² = .40'
>>> apa_f(1, 23, 15.2, 0.0004, 0.398, (0.15, 0.58))
'*F*(1, 23) = 15.20, *p* < .001, ηp² = .40, 90% CI [.15, .58]'
>>> ci_text(5.9, 7.4, limits=(1, 7))
'[5.90, 7.00]'
"""

from __future__ import annotations

import math

ALPHA = 0.05
"""The significance level of every test the analysis reports."""
MISSING = "–"
"""Printed for a statistic that could not be computed (an SD of one participant)."""
P_DECIMALS = 3
"""Decimals of a p value (more only where rounding would carry it across alpha)."""
VARIANCE_DECIMALS = 4
"""Decimals of a variance component (the mixed model's), in the text and in the table."""
DEMOGRAPHIC_DECIMALS = 1
"""Decimals of the demographics' M and SD, in the text and in the table."""
TAU_LIMITS = (-1.0, 1.0)
"""The range of Kendall's τ: its CIs are clipped to it."""


def number(value: float, decimals: int = 2, *, bounded: bool = False) -> str:
    """``value`` with ``decimals``; no leading zero when ``bounded`` (cannot exceed 1).

    NaN or infinity prints as an en dash; a value that rounds to zero has no sign.
    """
    if not math.isfinite(value):
        return MISSING
    text = f"{value:.{decimals}f}"
    if float(text) == 0.0:
        text = text.removeprefix("-")
    if bounded:
        text = no_leading_zero(text)
    return text


def no_leading_zero(text: str) -> str:
    """``0.40`` -> ``.40``, ``-0.40`` -> ``-.40`` (for a statistic bounded by 1)."""
    if text.startswith("0."):
        return text[1:]
    if text.startswith("-0."):
        return "-" + text[2:]
    return text


def p_text(p: float, alpha: float = ALPHA) -> str:
    """p without its relation sign: ``< .001``, ``> .999``, ``.030``, or ``n/a``.

    Three decimals, except where rounding would carry a p across ``alpha``
    (.0499 would print as .050 beside "significant"): then as many decimals as
    keep it on its side (``.0499``).
    """
    if math.isnan(p):
        return "n/a"
    if p < 0.001:
        return "< .001"
    if p > 0.999 and round(p, P_DECIMALS) >= 1.0:
        return "> .999"
    decimals = P_DECIMALS
    while decimals < 8 and (p < alpha) != (round(p, decimals) < alpha):
        decimals += 1
    return number(p, decimals, bounded=True)


def format_p(p: float, alpha: float = ALPHA) -> str:
    """p with its relation sign: ``< .001``, ``> .999``, else ``= .xxx`` (see :func:`p_text`)."""
    text = p_text(p, alpha)
    return text if text[0] in "<>" or text == "n/a" else f"= {text}"


def apa_p(p: float, alpha: float = ALPHA) -> str:
    """``*p* = .030``, ``*p* < .001``: the italic symbol with its relation and value."""
    return f"*p* {format_p(p, alpha)}"


def apa_f(
    df1: int,
    df2: int,
    f: float,
    p: float,
    np2: float,
    ci: tuple[float, float] | None = None,
) -> str:
    """``*F*(1, 23) = 15.20, *p* < .001, ηp² = .40[, 90% CI [.15, .58]]``."""
    text = f"*F*({df1}, {df2}) = {number(f)}, {apa_p(p)}, ηp² = {number(np2, bounded=True)}"
    if ci is not None:
        text += f", 90% CI {ci_text(*ci, bounded=True)}"
    return text


def clipped(
    low: float, high: float, limits: tuple[float, float] | None
) -> tuple[float, float, bool]:
    """``(low, high)`` clipped to ``limits``, and whether anything was cut off."""
    if limits is None or math.isnan(low) or math.isnan(high):
        return low, high, False
    new_low, new_high = max(low, limits[0]), min(high, limits[1])
    return new_low, new_high, (new_low, new_high) != (low, high)


def ci_text(
    low: float,
    high: float,
    decimals: int = 2,
    *,
    bounded: bool = False,
    limits: tuple[float, float] | None = None,
) -> str:
    """``[0.15, 0.58]``; ``[.15, .58]`` when ``bounded``; clipped to ``limits`` when given."""
    if math.isnan(low) or math.isnan(high):
        return f"[{MISSING}]"
    low, high, _ = clipped(low, high, limits)
    return f"[{number(low, decimals, bounded=bounded)}, {number(high, decimals, bounded=bounded)}]"


def apa_m_sd(m: float, sd: float, decimals: int = 2, *, bounded: bool = False) -> str:
    """``*M* = 4.20, *SD* = 1.10``; for a mean of τs (``bounded``) ``*M* = .52, *SD* = 0.11``.

    The SD keeps its leading zero: an SD of values in [-1, 1] can exceed 1.
    """
    return f"*M* = {number(m, decimals, bounded=bounded)}, *SD* = {number(sd, decimals)}"
