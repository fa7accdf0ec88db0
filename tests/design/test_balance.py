"""Balanced sets: equal sizes, lower imbalance than the serpentine start, honest statistics."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import kruskal

from study.design.balance import (
    FEATURES,
    _zscores,
    balance_report,
    balance_table,
    balanced_sets,
    imbalance,
    serpentine,
)
from study.design.scenario_file import Difficulty
from tests.design.conftest import synthetic_set


def random_features(n: int = 48, seed: int = 0) -> list[Difficulty]:
    rng = np.random.default_rng(seed)
    return [Difficulty(*rng.gamma(2.0, 1.0, size=len(FEATURES))) for _ in range(n)]


def test_serpentine_deals_equal_sets() -> None:
    labels = serpentine(np.arange(8), 4)
    assert labels.tolist() == [0, 1, 2, 3, 3, 2, 1, 0]


def test_sets_are_equal_in_size_and_deterministic() -> None:
    features = random_features()
    numbers = balanced_sets(features, 4)
    assert sorted(np.bincount(numbers)[1:].tolist()) == [12, 12, 12, 12]
    assert balanced_sets(features, 4) == numbers


@pytest.mark.parametrize("seed", range(3))
def test_balance_beats_the_serpentine_start_and_random_splits(seed: int) -> None:
    features = random_features(seed=seed)
    z = _zscores(features)
    found = imbalance(z, np.array(balanced_sets(features, 4)) - 1, 4)
    start = imbalance(z, serpentine(np.argsort(z.mean(axis=1), kind="stable"), 4), 4)
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.arange(4), 12)
    random_splits = [imbalance(z, rng.permutation(labels), 4) for _ in range(50)]
    assert found <= start
    assert found < min(random_splits)


def test_report_statistics_agree_with_scipy_and_numpy() -> None:
    features = random_features()
    numbers = balanced_sets(features, 4)
    scenarios = [
        replace(s, set_index=k, difficulty=d)
        for s, k, d in zip(synthetic_set().study, numbers, features, strict=True)
    ]
    report = balance_report(scenarios)
    assert report["features"] == list(FEATURES)
    for name in FEATURES:
        values = np.array([getattr(d, name) for d in features])
        groups = [values[np.array(numbers) == s] for s in (1, 2, 3, 4)]
        entry = report["by_feature"][name]
        assert entry["mean"] == pytest.approx([g.mean() for g in groups])
        assert entry["sd"] == pytest.approx([g.std(ddof=1) for g in groups])
        overall = np.concatenate(groups).std(ddof=1)
        spread = max(entry["mean"]) - min(entry["mean"])
        assert entry["max_smd"] == pytest.approx(spread / overall)
        assert entry["kruskal_p"] == pytest.approx(kruskal(*groups).pvalue)
        assert entry["max_smd"] < 0.3


def test_balance_table_lists_every_feature_with_its_set_means() -> None:
    features = random_features()
    numbers = balanced_sets(features, 4)
    scenarios = [
        replace(s, set_index=k, difficulty=d)
        for s, k, d in zip(synthetic_set().study, numbers, features, strict=True)
    ]
    report = balance_report(scenarios)
    lines = balance_table(report).splitlines()
    assert lines[0].split() == [
        "feature",
        "set",
        "1",
        "set",
        "2",
        "set",
        "3",
        "set",
        "4",
        "max",
        "SMD",
        "KW",
        "p",
    ]
    for line, name in zip(lines[1:], FEATURES, strict=True):
        fields = line.split()
        assert fields[0] == name
        assert [float(v) for v in fields[1:5]] == pytest.approx(
            report["by_feature"][name]["mean"], abs=5e-4
        )
