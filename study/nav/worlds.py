"""Random navigation worlds drawn from a seeded generator.

Obstacles are placed around the start-goal line (where they matter to the
policy) with their bounding discs at least ``obstacle_gap`` apart and clear of
start and goal. With ``obstacle_gap`` above the robot's diameter the free
space stays connected, so every goal is reachable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from study.errors import SceneError
from study.nav.catalog import Catalog, default_catalog
from study.nav.geometry import Obstacle, Pose, Scene


@dataclass(frozen=True)
class WorldDistribution:
    """The distribution random worlds are drawn from (the training YAML's ``worlds``)."""

    min_obstacles: int = 3
    max_obstacles: int = 7
    min_goal_distance: float = 1.5
    max_goal_distance: float = 7.0
    lateral_spread: float = 1.0
    facing_goal_fraction: float = 0.5
    heading_spread: float = math.pi
    obstacle_gap: float = 0.6
    start_margin: float = 0.5
    goal_margin: float = 0.5
    min_spread_length: float = 4.0
    max_attempts: int = 500


def sample_obstacle(
    rng: np.random.Generator, catalog: Catalog, obstacle_id: str, x: float, y: float
) -> Obstacle:
    """An obstacle of a random catalog class with jittered size and random yaw at (x, y)."""
    furniture = catalog.classes[int(rng.integers(len(catalog.classes)))]
    scale = 1.0 + rng.uniform(-catalog.size_jitter, catalog.size_jitter)
    length = furniture.length * scale
    width = length if furniture.shape == "circle" else furniture.width * scale
    return Obstacle(
        id=obstacle_id,
        semantic_class=furniture.name,
        shape=furniture.shape,
        x=float(x),
        y=float(y),
        yaw=float(rng.uniform(-math.pi, math.pi)),
        length=float(length),
        width=float(width),
        height=float(furniture.height * scale),
    )


def random_scene(
    rng: np.random.Generator,
    distribution: WorldDistribution = WorldDistribution(),
    *,
    n_obstacles: int | None = None,
    catalog: Catalog | None = None,
    scene_id: str = "",
) -> Scene:
    """Draw one world: start at the origin, a goal, and obstacles along the way."""
    catalog = catalog or default_catalog()
    count = (
        n_obstacles
        if n_obstacles is not None
        else int(rng.integers(distribution.min_obstacles, distribution.max_obstacles + 1))
    )
    goal_distance = rng.uniform(distribution.min_goal_distance, distribution.max_goal_distance)
    goal_bearing = rng.uniform(-math.pi, math.pi)
    goal = (goal_distance * math.cos(goal_bearing), goal_distance * math.sin(goal_bearing))
    if rng.random() < distribution.facing_goal_fraction:
        yaw = goal_bearing
    else:
        yaw = goal_bearing + rng.uniform(-distribution.heading_spread, distribution.heading_spread)
    start = Pose(0.0, 0.0, math.remainder(yaw, 2 * math.pi))
    along = np.array([math.cos(goal_bearing), math.sin(goal_bearing)])
    across = np.array([-along[1], along[0]])
    obstacles: list[Obstacle] = []
    for _ in range(distribution.max_attempts):
        if len(obstacles) == count:
            break
        t = rng.uniform(-0.1, 1.2) * max(goal_distance, distribution.min_spread_length)
        centre = along * t + across * rng.normal(0.0, distribution.lateral_spread)
        candidate = sample_obstacle(rng, catalog, f"o{len(obstacles) + 1}", *centre)
        if _fits(candidate, obstacles, start, goal, distribution):
            obstacles.append(candidate)
    else:
        if len(obstacles) < count:
            raise SceneError(
                f"could not place {count} obstacles in {distribution.max_attempts} attempts; "
                "lower the obstacle count or the gaps, or widen lateral_spread"
            )
    return Scene(start=start, goal=goal, obstacles=tuple(obstacles), id=scene_id)


def _fits(
    candidate: Obstacle,
    placed: list[Obstacle],
    start: Pose,
    goal: tuple[float, float],
    distribution: WorldDistribution,
) -> bool:
    r = candidate.bounding_radius
    if math.hypot(candidate.x - start.x, candidate.y - start.y) < r + distribution.start_margin:
        return False
    if math.hypot(candidate.x - goal[0], candidate.y - goal[1]) < r + distribution.goal_margin:
        return False
    return all(
        math.hypot(candidate.x - o.x, candidate.y - o.y)
        >= r + o.bounding_radius + distribution.obstacle_gap
        for o in placed
    )
