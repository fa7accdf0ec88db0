"""APA-style number formatting and results sentences.

>>> format_p(0.0004), format_p(0.0304), format_p(0.657)
('< .001', '= .030', '= .657')
>>> apa_f(1, 23, 15.2, 0.0004, 0.398)
'F(1, 23) = 15.20, p < .001, partial eta squared = .40'
"""

from __future__ import annotations

import math


def no_leading_zero(value: float, decimals: int) -> str:
    """``0.40`` -> ``.40`` for statistics bounded by 1 (p, eta squared, alpha)."""
    text = f"{value:.{decimals}f}"
    return text.replace("0.", ".", 1) if text.startswith(("0.", "-0.")) else text


def format_p(p: float) -> str:
    """``< .001`` below .001, else ``= .xxx`` (three decimals, no leading zero)."""
    if math.isnan(p):
        return "= n/a"
    return "< .001" if p < 0.001 else f"= {no_leading_zero(p, 3)}"


def apa_f(df1: int, df2: int, f: float, p: float, np2: float) -> str:
    """``F(1, 23) = 15.20, p < .001, partial eta squared = .40``."""
    return (
        f"F({df1}, {df2}) = {f:.2f}, p {format_p(p)}, "
        f"partial eta squared = {no_leading_zero(np2, 2)}"
    )


def apa_m_sd(m: float, sd: float, decimals: int = 2) -> str:
    """``M = 0.52, SD = 0.11``."""
    return f"M = {m:.{decimals}f}, SD = {sd:.{decimals}f}"
