"""Benchmarks of the robustness analyses: the mixed model, the sign-flip tests, long-string/IRV.

Run with::

    nice -n 10 .venv/bin/python -m pytest benchmarks/bench_robustness.py \
        --benchmark-enable --benchmark-only

The mixed model is fitted on the R fixture (24 participants x 48 trials, every random
slope kept) and on a simulated study of 100 participants x 48 trials; the sign-flip test
counts all 2^24 patterns of 24 contrast scores; long-string and IRV run on the blocks of
1,000 participants. Under ``--bench-smoke`` each runs once on a few participants.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from analysis.careless import CarelessResponding, response_quality
from analysis.mixed import mixed_model
from analysis.permutation import sign_flip_test
from study.protocol import load_protocol

FIXTURE = Path(__file__).parents[1] / "tests" / "fixtures" / "r" / "trials.csv"


def _trials(participants: int, seed: int = 1) -> pd.DataFrame:
    """``participants`` x 48 trials with participant intercepts and XAI slopes."""
    generator = np.random.default_rng(seed)
    rows = []
    for p in range(participants):
        intercept, slope = generator.normal(0, 0.1, 2)
        for s in range(48):
            xai, lidar = s % 2, (s // 2) % 2
            tau = 0.4 + 0.1 * xai + intercept + slope * (xai - 0.5) + generator.normal(0, 0.25)
            rows.append(
                {
                    "participant": f"P{p:03d}",
                    "scenario": f"s{(7 * s + p) % 48:02d}",
                    "xai": xai,
                    "lidar": lidar,
                    "tau": tau,
                }
            )
    return pd.DataFrame(rows)


def test_mixed_model_24_participants(benchmark, bench_smoke: bool) -> None:  # type: ignore[no-untyped-def]
    trials = _trials(4) if bench_smoke else pd.read_csv(FIXTURE)
    result = benchmark(mixed_model, trials)
    assert np.isfinite(result.coefficients["df"]).all()


def test_mixed_model_100_participants(benchmark, bench_smoke: bool) -> None:  # type: ignore[no-untyped-def]
    trials = _trials(4 if bench_smoke else 100)
    result = benchmark.pedantic(mixed_model, args=(trials,), rounds=1 if bench_smoke else 3)
    assert result.n_participants == trials["participant"].nunique()


def test_sign_flip_exact_24(benchmark, bench_smoke: bool) -> None:  # type: ignore[no-untyped-def]
    scores = np.random.default_rng(0).normal(0.05, 0.2, 6 if bench_smoke else 24)
    result = benchmark(sign_flip_test, scores)
    assert result.method == "exact"


def test_response_quality_1000_participants(benchmark, bench_smoke: bool) -> None:  # type: ignore[no-untyped-def]
    questionnaire = load_protocol().questionnaire
    participants = 4 if bench_smoke else 1000
    generator = np.random.default_rng(2)
    items = list(questionnaire.item_ids)
    blocks = [(f"P{p:04d}", b) for p in range(participants) for b in range(1, 5)]
    scored = pd.DataFrame(
        {
            "participant": np.repeat([p for p, _ in blocks], len(items)),
            "block": np.repeat([b for _, b in blocks], len(items)),
            "condition": "XAI",
            "item": items * len(blocks),
            "answer": generator.integers(1, 8, len(blocks) * len(items)),
        }
    )
    none_failed = pd.DataFrame(columns=["participant", "block"])
    table = benchmark(response_quality, scored, questionnaire, CarelessResponding(), none_failed)
    assert len(table) == len(blocks)
