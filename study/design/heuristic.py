"""What a participant could score without the display: rankings by nearness, as a baseline.

A participant who ignores the outlines and rays can still rank the objects by
what anyone sees in the scene. Two such strategies are scored here against a
scenario's ground truth, with the trial's own score (Kendall's tau-b,
:mod:`study.scoring`):

- **path**: nearer to the robot's drive is more important (each object's
  smallest clearance from any pose ``p_0 .. p_T`` of the expected drive);
- **halt**: nearer to the robot where it halts is more important (each
  object's clearance from the halt pose, the ground-truth state).

A set whose ground truths these strategies reproduce (tau near 1) tests
nothing the display adds; the generator keeps the set's mean of both no higher
than the set made before any stability gate (:mod:`study.design.scenarios`),
and ``xvr analyze`` reports each condition's tau beside the strategies' on the
same trials.

>>> from study.nav.geometry import Obstacle, Pose, Scene
>>> scene = Scene(
...     start=Pose(0.0, 0.0, 0.0), goal=(4.0, 0.0),
...     obstacles=(Obstacle("o1", "box", "box", 1.0, 0.5, 0.0, 0.5, 0.5, 0.5),
...                Obstacle("o2", "box", "box", 3.0, 2.0, 0.0, 0.5, 0.5, 0.5)),
... )
>>> baseline = nearness_baseline(scene, (Pose(0, 0, 0), Pose(1, 0, 0)), 1, (0.8, 0.2))
>>> baseline.path_distance[0] < baseline.path_distance[1], baseline.path_tau, baseline.halt_tau
(True, 1.0, 1.0)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import rankdata

from study.nav.geometry import ObstacleArrays, Pose, Scene, clearance
from study.scoring import ranking_tau

STRATEGIES = ("path", "halt")
"""The nearness strategies, in the order they are reported."""


@dataclass(frozen=True)
class NearnessBaseline:
    """One scenario's nearness strategies: distances per object and their tau vs the truth.

    Distances (m, aligned with the scene's obstacles) are clearances of the
    robot's centre from each obstacle's footprint; a tau is NaN for a
    constant ground truth.
    """

    path_distance: tuple[float, ...]
    halt_distance: tuple[float, ...]
    path_tau: float
    halt_tau: float

    def as_dict(self, ids: Sequence[str]) -> dict[str, Any]:
        return {
            "path_tau": self.path_tau,
            "halt_tau": self.halt_tau,
            "path_distance": dict(zip(ids, self.path_distance, strict=True)),
            "halt_distance": dict(zip(ids, self.halt_distance, strict=True)),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], ids: Sequence[str]) -> NearnessBaseline:
        return cls(
            path_distance=tuple(float(data["path_distance"][i]) for i in ids),
            halt_distance=tuple(float(data["halt_distance"][i]) for i in ids),
            path_tau=float(data["path_tau"]),
            halt_tau=float(data["halt_tau"]),
        )

    def distance(self, strategy: str) -> tuple[float, ...]:
        """The distances a strategy ranks by (``"path"`` or ``"halt"``)."""
        return self.path_distance if strategy == "path" else self.halt_distance


def nearness_ranks(distance: Sequence[float]) -> np.ndarray:
    """Average ranks (1 = nearest, the strategy's most important) of per-object distances."""
    return np.asarray(rankdata(np.asarray(distance, dtype=float), method="average"), dtype=float)


def strategy_tau(distance: Sequence[float], importance: Sequence[float]) -> float:
    """Kendall's tau-b of the nearest-first ranking against an importance (NaN if constant)."""
    return ranking_tau(nearness_ranks(distance), np.asarray(importance, dtype=float))


def nearness_baseline(
    scene: Scene, path: Sequence[Pose], halt_step: int, importance: Sequence[float]
) -> NearnessBaseline:
    """The path and halt strategies of one scenario (pure geometry, no policy)."""
    singles = [ObstacleArrays.from_obstacles((o,)) for o in scene.obstacles]
    halt = path[halt_step]
    path_distance = tuple(min(clearance(a, p.x, p.y) for p in path) for a in singles)
    halt_distance = tuple(clearance(a, halt.x, halt.y) for a in singles)
    return NearnessBaseline(
        path_distance=path_distance,
        halt_distance=halt_distance,
        path_tau=strategy_tau(path_distance, importance),
        halt_tau=strategy_tau(halt_distance, importance),
    )
