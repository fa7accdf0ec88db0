"""Splitting the study scenarios into sets of equal difficulty, and reporting how equal they are.

:func:`balanced_sets` standardises every :class:`~study.design.scenario_file.Difficulty`
feature (z-scores over all scenarios), deals the scenarios into the sets in
serpentine order of their mean z-score (1 2 3 4 4 3 2 1 ...), then swaps pairs
of scenarios between sets while a swap lowers the imbalance

.. math:: J = \\sum_{f} \\sum_{k} (\\bar z_{f,k})^2,

the squared distance of the set means from the overall mean (0), summed over
features. Every step is deterministic, so the split is a function of the
features alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import astuple, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import kruskal

from study.design.scenario_file import Difficulty, Scenario

FEATURES = tuple(f.name for f in fields(Difficulty))


def _zscores(features: Sequence[Difficulty]) -> NDArray[np.float64]:
    values = np.array([astuple(d) for d in features], dtype=float)
    spread = values.std(axis=0)
    return (values - values.mean(axis=0)) / np.where(spread > 0, spread, 1.0)


def imbalance(z: NDArray[np.float64], labels: NDArray[np.int64], n_sets: int) -> float:
    """``J``: the summed squared set means of the standardised features."""
    means = np.stack([z[labels == k].mean(axis=0) for k in range(n_sets)])
    return float((means**2).sum())


def serpentine(order: NDArray[np.int64], n_sets: int) -> NDArray[np.int64]:
    """Set label (from 0) of each item when items are dealt in ``order`` 0 1 .. n-1 n-1 .. 0."""
    cycle = np.concatenate([np.arange(n_sets), np.arange(n_sets)[::-1]])
    labels = np.empty(len(order), dtype=np.int64)
    labels[order] = cycle[np.arange(len(order)) % (2 * n_sets)]
    return labels


def balanced_sets(features: Sequence[Difficulty], n_sets: int) -> list[int]:
    """Set number (from 1) of each scenario; sets are equally large and balanced for difficulty."""
    z = _zscores(features)
    labels = serpentine(np.argsort(z.mean(axis=1), kind="stable"), n_sets)
    best = imbalance(z, labels, n_sets)
    improved = True
    while improved:
        improved = False
        for i in range(len(labels)):
            for j in range(i + 1, len(labels)):
                if labels[i] == labels[j]:
                    continue
                labels[i], labels[j] = labels[j], labels[i]
                trial = imbalance(z, labels, n_sets)
                if trial < best - 1e-12:
                    best, improved = trial, True
                else:
                    labels[i], labels[j] = labels[j], labels[i]
    return [int(k) + 1 for k in labels]


def balance_report(scenarios: Sequence[Scenario]) -> dict[str, Any]:
    """Per feature: mean and SD per set, the largest standardised mean difference, Kruskal-Wallis.

    ``max_smd`` is (largest set mean - smallest set mean) / SD over all
    scenarios; ``kruskal_h``/``kruskal_p`` test that the sets differ
    (``scipy.stats.kruskal``; a large p is what balance looks like).
    """
    numbers = sorted({s.set_index for s in scenarios if s.set_index is not None})
    report: dict[str, Any] = {"features": list(FEATURES), "sets": numbers, "by_feature": {}}
    for name in FEATURES:
        values = np.array([getattr(s.difficulty, name) for s in scenarios])
        groups = [
            np.array([getattr(s.difficulty, name) for s in scenarios if s.set_index == k])
            for k in numbers
        ]
        means = [float(g.mean()) for g in groups]
        spread = float(values.std(ddof=1)) if len(values) > 1 else 0.0
        entry: dict[str, Any] = {
            "mean": means,
            "sd": [float(g.std(ddof=1)) if len(g) > 1 else 0.0 for g in groups],
            "max_smd": (max(means) - min(means)) / spread if spread > 0 else 0.0,
        }
        if len(numbers) > 1 and len(set(values.tolist())) > 1:
            test = kruskal(*groups)
            entry.update(kruskal_h=float(test.statistic), kruskal_p=float(test.pvalue))
        report["by_feature"][name] = entry
    return report


def balance_table(report: dict[str, Any]) -> str:
    """The report as a plain-text table: one row per feature, set means, max SMD, KW p."""
    sets = report["sets"]
    head = f"{'feature':<18}" + "".join(f"{'set ' + str(k):>9}" for k in sets)
    lines = [head + f"{'max SMD':>9}{'KW p':>7}"]
    for name, entry in report["by_feature"].items():
        means = "".join(f"{m:9.3f}" for m in entry["mean"])
        p = entry.get("kruskal_p", float("nan"))
        lines.append(f"{name:<18}{means}{entry['max_smd']:9.2f}{p:7.2f}")
    return "\n".join(lines)
