"""How robust a ground truth is: its ranking under small moves of the halt and start poses.

The ground truth (docs/xai.md) is the object importance at one state, the last
policy step before the halt. The actor is a ReLU network, so its input
gradient is piecewise constant and can jump when the state moves a little.
This module measures that per scenario:

- **halt**: the halt pose moved by every point of a grid of +-1 cm forward,
  +-1 cm sideways (robot frame) and +-1 deg of heading (the 26 non-zero points
  of {-1, 0, 1}^3, :meth:`PerturbationGrid.halt_offsets`), explained again;
- **start**: the drive repeated from a start pose moved by one step along
  one axis (6 poses, :meth:`PerturbationGrid.start_offsets`), explained at its
  own halt state;
- **radius**: the largest grid scale ``s`` (in steps of
  :data:`RADIUS_STEP` up to :data:`MAX_RADIUS`; the grid of scale ``s`` moves
  by ``s`` cm and ``s`` deg) such that the halt grid of every scale up to ``s``
  keeps the full ranking (:func:`stability_radius`); 0 when the smallest
  scale already changes it;
- **flicker**: over one drive, the share of consecutive policy steps whose
  full ranking is the same (the XAI outlines change when it differs).

Each perturbation set is summarised by :func:`compare_rankings`: the share
that keeps the full ranking (same average ranks: ties must stay ties), the
share that keeps the top object(s), and the mean Kendall tau-b between the
perturbed importance and the reference ranks.

>>> reference = np.array([0.9, 0.5, 0.1])
>>> perturbed = np.array([[0.8, 0.6, 0.0], [0.4, 0.5, 0.1]])
>>> result = compare_rankings(reference, perturbed)
>>> result.perturbations, result.ranking_kept, result.top_kept, round(result.mean_tau, 3)
(2, 0.5, 0.5, 0.667)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from itertools import product
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import rankdata

from study.nav.geometry import Pose, Scene
from study.nav.world import World
from study.scoring import ranking_tau, ranking_taus
from study.xai.errors import AttributionError
from study.xai.rollout import rollout

if TYPE_CHECKING:  # torch is imported only where a policy runs
    from study.xai.live import Explainer

RADIUS_STEP = 0.25
"""Scale step of :func:`stability_radius`: 0.25 cm of position and 0.25 deg of heading."""

MAX_RADIUS = 5.0
"""The largest scale :func:`stability_radius` tries (5 cm / 5 deg)."""

GATE_RADIUS = 2.0
"""The smallest radius scenario generation keeps by default (2 cm / 2 deg: moves no
participant can see must not change a ground truth)."""

SATURATION = 0.9999
"""A velocity action ``a_v`` above this counts as saturated (tanh flat: raw g nearly 0)."""


@dataclass(frozen=True)
class PerturbationGrid:
    """The pose perturbations: ``position_m`` forward/sideways in the robot's frame, ``yaw_deg``."""

    position_m: float = 0.01
    yaw_deg: float = 1.0

    def __post_init__(self) -> None:
        if not (self.position_m >= 0 and self.yaw_deg >= 0) or self.position_m == self.yaw_deg == 0:
            raise AttributionError(
                f"perturbation steps must be >= 0 and not both 0, got {self.position_m} m and "
                f"{self.yaw_deg} deg"
            )

    def halt_offsets(self) -> tuple[tuple[float, float, float], ...]:
        """The 26 (forward m, left m, yaw rad) offsets of {-1, 0, 1}^3 without the origin."""
        steps = (self.position_m, self.position_m, math.radians(self.yaw_deg))
        return tuple(
            (a * steps[0], b * steps[1], c * steps[2])
            for a, b, c in product((-1, 0, 1), repeat=3)
            if (a, b, c) != (0, 0, 0)
        )

    def start_offsets(self) -> tuple[tuple[float, float, float], ...]:
        """The 6 one-axis offsets: +-forward, +-left, +-yaw."""
        steps = (self.position_m, self.position_m, math.radians(self.yaw_deg))
        offsets = []
        for axis in range(3):
            for sign in (-1, 1):
                offset = [0.0, 0.0, 0.0]
                offset[axis] = sign * steps[axis]
                offsets.append((offset[0], offset[1], offset[2]))
        return tuple(offsets)


@dataclass(frozen=True)
class RankingStability:
    """How often a set of perturbed importances keeps the reference ranking.

    Attributes
    ----------
    perturbations
        Number of perturbed importances compared.
    ranking_kept
        Share with the same full ranking (equal average ranks).
    top_kept
        Share with the same most important object(s).
    mean_tau, min_tau
        Kendall's tau-b between the reference ranks and each perturbed
        importance (a constant perturbed importance counts as 0).
    """

    perturbations: int
    ranking_kept: float
    top_kept: float
    mean_tau: float
    min_tau: float

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


@dataclass(frozen=True)
class ScenarioStability:
    """A scenario's ground truth under halt-pose and start-pose perturbations (see module doc).

    ``radius`` is the halt pose's :func:`stability_radius` (cm and deg), None
    where it was not measured (scenario files before version 3).
    """

    halt: RankingStability
    start: RankingStability
    radius: float | None = None

    def as_dict(self) -> dict[str, Any]:
        radius = {} if self.radius is None else {"radius": self.radius}
        return {"halt": self.halt.as_dict(), "start": self.start.as_dict(), **radius}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScenarioStability:
        return cls(
            RankingStability(**data["halt"]), RankingStability(**data["start"]), data.get("radius")
        )


def _ranks(importance: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(rankdata(-importance, method="average", axis=-1), dtype=np.float64)


def compare_rankings(reference: ArrayLike, perturbed: ArrayLike) -> RankingStability:
    """Compare perturbed importances (P, n) with a reference importance (n,).

    Pure: see :class:`RankingStability` for what is counted. Exact equality
    decides ranks and ties, as in :func:`study.xai.attribution.ground_truth`.
    """
    ref = np.asarray(reference, dtype=np.float64)
    rows = np.asarray(perturbed, dtype=np.float64)
    if ref.ndim != 1 or rows.ndim != 2 or rows.shape[1] != ref.shape[0] or len(rows) == 0:
        raise AttributionError(
            f"compare_rankings needs a reference (n,) and perturbed (P, n) with P >= 1, got "
            f"{ref.shape} and {rows.shape}"
        )
    ref_ranks = _ranks(ref)
    kept = np.all(_ranks(rows) == ref_ranks, axis=1)
    top = ref == ref.max()
    top_kept = np.all((rows == rows.max(axis=1, keepdims=True)) == top, axis=1)
    taus = ranking_taus(np.broadcast_to(ref_ranks, rows.shape), rows)
    taus = np.where(np.isnan(taus), 0.0, taus)
    return RankingStability(
        perturbations=len(rows),
        ranking_kept=float(kept.mean()),
        top_kept=float(top_kept.mean()),
        mean_tau=float(taus.mean()),
        min_tau=float(taus.min()),
    )


def same_ranking_share(importance: ArrayLike) -> float:
    """Share of consecutive rows (T, n) with one full ranking (1 = no flicker); NaN if T < 2."""
    rows = np.asarray(importance, dtype=np.float64)
    if rows.ndim != 2:
        raise AttributionError(f"importance over a drive must be (T, n), got {rows.shape}")
    if len(rows) < 2:
        return math.nan
    ranks = _ranks(rows)
    return float(np.all(ranks[1:] == ranks[:-1], axis=1).mean())


def offset_pose(pose: Pose, offset: tuple[float, float, float]) -> Pose:
    """``pose`` moved ``offset = (forward, left, yaw)`` in its own frame."""
    forward, left, turn = offset
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return Pose(
        pose.x + c * forward - s * left,
        pose.y + s * forward + c * left,
        math.remainder(pose.yaw + turn, 2 * math.pi),
    )


def importance_at(explainer: Explainer, world: World, poses: Sequence[Pose]) -> NDArray[np.float32]:
    """Object importance (P, n) at each pose (argmin mapping), by the explainer's method."""
    scans = [world.scan(p) for p in poses]
    states = np.stack([world.state(p, scan) for p, scan in zip(poses, scans, strict=True)])
    return explainer.explain_batch(
        states,
        np.stack([s.distances for s in scans]),
        np.stack([s.hit_index for s in scans]),
        len(world.scene.obstacles),
    ).importance


def drive_path(explainer: Explainer, world: World, start: Pose, steps: int) -> list[Pose]:
    """Poses ``p_0 .. p_steps`` of the policy's drive from ``start`` (no early stop)."""
    return [start, *(step.next_pose for step in rollout(explainer, world, steps, start=start))]


def halt_stability(
    explainer: Explainer,
    world: World,
    halt_pose: Pose,
    reference: ArrayLike,
    grid: PerturbationGrid = PerturbationGrid(),
) -> RankingStability:
    """The reference importance against the halt pose moved by every grid offset."""
    poses = [offset_pose(halt_pose, o) for o in grid.halt_offsets()]
    return compare_rankings(reference, importance_at(explainer, world, poses))


def radius_scales(up_to: float = MAX_RADIUS) -> tuple[float, ...]:
    """The scales :func:`stability_radius` tries: :data:`RADIUS_STEP`, 2 steps, .. ``up_to``.

    >>> radius_scales(1.0)
    (0.25, 0.5, 0.75, 1.0)
    """
    return tuple(RADIUS_STEP * k for k in range(1, round(up_to / RADIUS_STEP) + 1))


def stability_radius(
    explainer: Explainer,
    world: World,
    halt_pose: Pose,
    reference: ArrayLike,
    up_to: float = MAX_RADIUS,
) -> float:
    """The largest scale ``s`` <= ``up_to`` whose halt grids up to ``s`` all keep the ranking.

    The grid of scale ``s`` moves the halt pose by ``s`` cm and ``s`` deg
    (:class:`PerturbationGrid`); the scales are tried from the smallest and the
    first that changes the full ranking ends the search, so the radius
    certifies every scale below it (a ranking kept at 2 cm but changed at
    1.5 cm has radius 1.25). 0 when the smallest scale changes it.
    """
    radius = 0.0
    for scale in radius_scales(up_to):
        grid = PerturbationGrid(scale / 100, scale)
        if halt_stability(explainer, world, halt_pose, reference, grid).ranking_kept < 1:
            break
        radius = scale
    return radius


def radius_summary(radii: Sequence[float | None]) -> str:
    """One line on a set of stability radii: range, median and the count at each radius.

    >>> print(radius_summary([2.0, 2.5, 2.0, 5.0, None]))  # doctest: +NORMALIZE_WHITESPACE
    stability radius (cm and deg) of 4 scenarios: min 2.00, median 2.25, max 5.00
    (2.00: 2, 2.50: 1, 5.00: 1); 1 not measured
    """
    measured = sorted(r for r in radii if r is not None)
    missing = len(radii) - len(measured)
    unmeasured = f"; {missing} not measured" if missing else ""
    if not measured:
        return f"stability radius: not measured{unmeasured}"
    values, counts = np.unique(measured, return_counts=True)
    spread = ", ".join(f"{v:.2f}: {c}" for v, c in zip(values, counts, strict=True))
    return (
        f"stability radius (cm and deg) of {len(measured)} scenarios: min {measured[0]:.2f}, "
        f"median {float(np.median(measured)):.2f}, max {measured[-1]:.2f} ({spread}){unmeasured}"
    )


def start_stability(
    explainer: Explainer,
    world: World,
    halt_step: int,
    reference: ArrayLike,
    grid: PerturbationGrid = PerturbationGrid(),
) -> RankingStability:
    """The reference against the halt state of drives from the start moved by each offset.

    Each drive runs ``halt_step`` moves from its start (the ground-truth state
    is the state at ``path[halt_step]``), without stopping at a collision.
    """
    start = world.scene.start
    halts = [
        drive_path(explainer, world, offset_pose(start, o), halt_step)[-1]
        for o in grid.start_offsets()
    ]
    return compare_rankings(reference, importance_at(explainer, world, halts))


def scenario_stability(
    explainer: Explainer,
    scene: Scene,
    halt_pose: Pose,
    halt_step: int,
    reference: ArrayLike,
    grid: PerturbationGrid = PerturbationGrid(),
    world: World | None = None,
    with_radius: bool = False,
) -> ScenarioStability:
    """Halt-pose and start-pose stability of one scenario's reference importance.

    ``with_radius`` also measures the :func:`stability_radius` (up to 520 more explanations).
    """
    world = world or World(scene, explainer.settings)
    return ScenarioStability(
        halt=halt_stability(explainer, world, halt_pose, reference, grid),
        start=start_stability(explainer, world, halt_step, reference, grid),
        radius=stability_radius(explainer, world, halt_pose, reference) if with_radius else None,
    )


@dataclass(frozen=True)
class DriveStability:
    """One scenario's drive under the policy: its ground truth and how robust it is.

    ``ranking`` is the ground truth at the halt state of the policy's own drive
    from the scene's start (``halt_step`` moves); ``same_ranking_share`` is over
    the ``halt_step + 1`` states of that drive; ``a_v`` is the velocity action
    at the halt state and ``saturated`` whether it exceeds :data:`SATURATION`.
    """

    scenario_id: str
    ranking: tuple[str, ...]
    importance: tuple[float, ...]
    stability: ScenarioStability
    same_ranking_share: float
    a_v: float
    saturated: bool

    def as_row(self) -> dict[str, Any]:
        """A flat table row (for CSV)."""
        row: dict[str, Any] = {"scenario": self.scenario_id, "ranking": " ".join(self.ranking)}
        for kind, result in (("halt", self.stability.halt), ("start", self.stability.start)):
            row.update({f"{kind}_{k}": v for k, v in result.as_dict().items()})
        row.update(
            radius=self.stability.radius,
            same_ranking_share=self.same_ranking_share,
            a_v=self.a_v,
            saturated=self.saturated,
        )
        return row


def drive_stability(
    explainer: Explainer,
    scene: Scene,
    halt_step: int,
    grid: PerturbationGrid = PerturbationGrid(),
    with_radius: bool = False,
) -> DriveStability:
    """Drive ``scene`` with the explainer's policy and measure its ground truth's stability.

    ``with_radius``: also its :func:`stability_radius` (see :func:`scenario_stability`).
    """
    world = World(scene, explainer.settings)
    path = drive_path(explainer, world, scene.start, halt_step)
    importance = importance_at(explainer, world, path)
    reference = importance[-1]
    a_v = float(explainer.act(world.state(path[-1]))[0])
    ids = scene.obstacle_ids
    return DriveStability(
        scenario_id=scene.id,
        ranking=tuple(ids[i] for i in np.argsort(-reference.astype(np.float64), kind="stable")),
        importance=tuple(float(v) for v in reference),
        stability=scenario_stability(
            explainer, scene, path[-1], halt_step, reference, grid, world, with_radius
        ),
        same_ranking_share=same_ranking_share(importance),
        a_v=a_v,
        saturated=a_v > SATURATION,
    )


def summarise(drives: Sequence[DriveStability]) -> dict[str, float | int]:
    """The figures of a set of drives: change rates, affected scenarios, flicker, saturation.

    ``*_ranking_changed``/``*_top_changed`` are the shares of all perturbations
    (every scenario has the same count) that change the full ranking / the top
    object; ``*_affected`` counts scenarios with at least one change.
    """
    if not drives:
        raise AttributionError("summarise needs at least one drive")
    summary: dict[str, float | int] = {"scenarios": len(drives)}
    for kind in ("halt", "start"):
        results = [getattr(d.stability, kind) for d in drives]
        summary.update(
            {
                f"{kind}_perturbations": int(sum(r.perturbations for r in results)),
                f"{kind}_ranking_changed": float(np.mean([1 - r.ranking_kept for r in results])),
                f"{kind}_top_changed": float(np.mean([1 - r.top_kept for r in results])),
                f"{kind}_mean_tau": float(np.mean([r.mean_tau for r in results])),
                f"{kind}_affected": sum(r.ranking_kept < 1 for r in results),
                f"{kind}_all_kept": sum(r.ranking_kept == 1 for r in results),
            }
        )
    radii = [d.stability.radius for d in drives if d.stability.radius is not None]
    if radii:
        summary.update(
            radius_min=float(min(radii)),
            radius_median=float(np.median(radii)),
            radius_max=float(max(radii)),
        )
    shares = [d.same_ranking_share for d in drives if not math.isnan(d.same_ranking_share)]
    summary["same_ranking_share"] = float(np.mean(shares)) if shares else math.nan
    summary["saturated_halts"] = sum(d.saturated for d in drives)
    return summary


def ranking_agreement(
    first: Sequence[Sequence[str]], second: Sequence[Sequence[str]]
) -> dict[str, float]:
    """How two methods' rankings of the same scenarios agree (aligned lists of id rankings).

    ``same_ranking`` and ``same_top`` are shares of scenarios; ``mean_tau`` the
    mean Kendall tau-b between the two rankings.
    """
    if len(first) != len(second) or not first:
        raise AttributionError("ranking_agreement needs two aligned, non-empty lists of rankings")
    taus, same, top = [], 0, 0
    for a, b in zip(first, second, strict=True):
        ids = sorted(a)
        position_b = {obj: rank for rank, obj in enumerate(b, start=1)}
        position_a = {obj: rank for rank, obj in enumerate(a, start=1)}
        taus.append(ranking_tau([position_a[i] for i in ids], [-position_b[i] for i in ids]))
        same += tuple(a) == tuple(b)
        top += a[0] == b[0]
    return {
        "same_ranking": same / len(first),
        "same_top": top / len(first),
        "mean_tau": float(np.mean(taus)),
    }
