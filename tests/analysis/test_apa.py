"""The APA number rules of :mod:`analysis.apa`, one test per rule."""

from __future__ import annotations

import math

import pytest

from analysis.apa import (
    MISSING,
    TAU_LIMITS,
    apa_f,
    apa_m_sd,
    ci_text,
    clipped,
    format_p,
    number,
    p_text,
)


def test_a_statistic_bounded_by_one_has_no_leading_zero() -> None:
    assert number(0.70, bounded=True) == ".70"  # eta squared
    assert number(0.30, bounded=True) == ".30"  # r
    assert number(-0.40, bounded=True) == "-.40"  # a negative correlation
    assert number(1.0, bounded=True) == "1.00"
    assert p_text(0.042) == ".042"


def test_a_statistic_that_can_exceed_one_keeps_its_leading_zero() -> None:
    assert number(5.70) == "5.70"  # F
    assert number(0.49) == "0.49"  # F below 1
    assert number(4.20) == "4.20"  # M of a Likert score
    assert number(-0.26) == "-0.26"  # a mean difference
    assert apa_m_sd(0.52, 0.11, bounded=True) == "*M* = .52, *SD* = 0.11"  # SD of τs can pass 1


def test_a_value_that_rounds_to_zero_has_no_sign() -> None:
    assert number(-0.001) == "0.00"
    assert number(-0.004, bounded=True) == ".00"
    assert number(-0.00004, 4) == "0.0000"
    assert ci_text(-0.003, 0.2, bounded=True) == "[.00, .20]"
    assert "-" not in apa_f(1, 7, 0.0, 0.99, -0.0001)


@pytest.mark.parametrize(
    ("p", "printed"),
    [
        (0.0004, "< .001"),
        (0.001, "= .001"),
        (0.0304, "= .030"),
        (0.657, "= .657"),
        (0.9993, "= .999"),
        (0.9996, "> .999"),
        (1.0, "> .999"),
        (0.0499, "= .0499"),
    ],
)
def test_p_has_three_decimals_and_is_never_1000(p: float, printed: str) -> None:
    assert format_p(p) == printed
    assert "1.000" not in format_p(p)


def test_a_value_that_could_not_be_computed_is_an_en_dash() -> None:
    assert number(math.nan) == MISSING
    assert number(math.inf) == MISSING
    assert ci_text(math.nan, 1.0) == f"[{MISSING}]"
    assert p_text(math.nan) == "n/a"


def test_the_ci_of_a_bounded_scale_is_clipped_to_it() -> None:
    assert ci_text(5.9, 7.4, limits=(1, 7)) == "[5.90, 7.00]"
    assert ci_text(0.8, 1.06, bounded=True, limits=TAU_LIMITS) == "[.80, 1.00]"
    assert ci_text(-1.2, -0.5, bounded=True, limits=TAU_LIMITS) == "[-1.00, -.50]"
    assert clipped(0.8, 1.06, TAU_LIMITS) == (0.8, 1.0, True)
    assert clipped(0.2, 0.6, TAU_LIMITS) == (0.2, 0.6, False)
    assert ci_text(5.9, 7.4) == "[5.90, 7.40]"  # no limits: a difference, not clipped


def test_the_f_sentence_uses_the_same_decimals_as_the_tables() -> None:
    assert apa_f(1, 23, 15.2, 0.0004, 0.398, (0.15, 0.58)) == (
        "*F*(1, 23) = 15.20, *p* < .001, ηp² = .40, 90% CI [.15, .58]"
    )
