"""Obstacles, scenes and the vectorised geometry of the 2-D world.

World frame: metres, angles counter-clockwise with 0 along +x. An obstacle is
an oriented rectangle (``box``) or a ``circle``; a :class:`Scene` is a robot
start pose, a goal and the obstacles. :class:`ObstacleArrays` holds a scene's
obstacles as numpy arrays so that ray casting and clearance run without a
Python loop over rays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from study.errors import SceneError
from study.nav.catalog import Shape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

NO_HIT = -1
"""Hit index of a ray that hits nothing within range."""


@dataclass(frozen=True)
class Pose:
    """A planar pose: position in metres, heading ``yaw`` in radians."""

    x: float
    y: float
    yaw: float

    def as_dict(self) -> dict[str, float]:
        """``{"x", "y", "yaw"}``: as the headset protocol and the scenario file write a pose."""
        return {"x": self.x, "y": self.y, "yaw": self.yaw}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Pose:
        """The pose ``{"x", "y", "yaw"}`` describes (the inverse of :meth:`as_dict`)."""
        return cls(float(data["x"]), float(data["y"]), float(data["yaw"]))


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: ``length`` along its own x axis, ``width`` along its y axis.

    For a circle ``length == width`` is the diameter and ``yaw`` only matters
    to a renderer.
    """

    id: str
    semantic_class: str
    shape: Shape
    x: float
    y: float
    yaw: float
    length: float
    width: float
    height: float

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest centred disc holding the footprint."""
        if self.shape == "circle":
            return self.length / 2
        return math.hypot(self.length, self.width) / 2

    def corners(self) -> FloatArray:
        """The four corners of a box footprint, counter-clockwise, shape (4, 2)."""
        hx, hy = self.length / 2, self.width / 2
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + (self.x, self.y)


@dataclass(frozen=True)
class Scene:
    """A navigation scene: where the robot starts, where it goes, what is in the way."""

    start: Pose
    goal: tuple[float, float]
    obstacles: tuple[Obstacle, ...]
    id: str = ""
    arrays: ObstacleArrays = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        ids = [o.id for o in self.obstacles]
        if len(set(ids)) != len(ids):
            raise SceneError(f"scene {self.id!r}: obstacle ids must be unique, got {ids}")
        object.__setattr__(self, "arrays", ObstacleArrays.from_obstacles(self.obstacles))

    @property
    def obstacle_ids(self) -> tuple[str, ...]:
        return tuple(o.id for o in self.obstacles)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (the scenario file's ``scene`` part)."""
        return {
            "id": self.id,
            "start": self.start.as_dict(),
            "goal": {"x": self.goal[0], "y": self.goal[1]},
            "obstacles": [
                {
                    "id": o.id,
                    "class": o.semantic_class,
                    "shape": o.shape,
                    "x": o.x,
                    "y": o.y,
                    "yaw": o.yaw,
                    "length": o.length,
                    "width": o.width,
                    "height": o.height,
                }
                for o in self.obstacles
            ],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scene:
        """Parse :meth:`to_dict`'s form; a malformed description raises :class:`SceneError`."""
        name = data.get("id", "") if isinstance(data, dict) else ""
        try:
            start = data["start"]
            goal = data["goal"]
            obstacles = tuple(
                Obstacle(
                    id=str(o["id"]),
                    semantic_class=str(o["class"]),
                    shape=_shape(o["shape"]),
                    x=_number(o["x"]),
                    y=_number(o["y"]),
                    yaw=_number(o["yaw"]),
                    length=_positive(o["length"]),
                    width=_positive(o["width"]),
                    height=_positive(o["height"]),
                )
                for o in data["obstacles"]
            )
            return cls(
                start=Pose(_number(start["x"]), _number(start["y"]), _number(start["yaw"])),
                goal=(_number(goal["x"]), _number(goal["y"])),
                obstacles=obstacles,
                id=str(name),
            )
        except KeyError as exc:
            raise SceneError(f"scene {name!r}: missing key {exc}") from exc
        except (TypeError, ValueError) as exc:
            raise SceneError(f"scene {name!r}: {exc}") from exc


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"expected a finite number, got {value!r}")
    return float(value)


def _positive(value: Any) -> float:
    number = _number(value)
    if number <= 0:
        raise ValueError(f"expected a positive size, got {value!r}")
    return number


def _shape(value: Any) -> Shape:
    if value not in ("box", "circle"):
        raise ValueError(f"shape must be 'box' or 'circle', got {value!r}")
    return value


@dataclass(frozen=True)
class ObstacleArrays:
    """A scene's obstacles as arrays, boxes and circles apart.

    ``box_index`` and ``circle_index`` give each row's position in the scene's
    obstacle tuple, so casts report hits by that position.
    """

    box_index: IntArray
    box_rotation: FloatArray  # (2 nb, 2): world -> box-frame x rows, then y rows
    box_offset: FloatArray  # (2 nb,): box centres in their own frames, x rows then y rows
    box_half_flat: FloatArray  # (2 nb,): half length for x rows, half width for y rows
    circle_index: IntArray
    circle_center: FloatArray  # (nc, 2)
    circle_radius: FloatArray  # (nc,)
    column_index: IntArray = field(repr=False)  # obstacle index of each cast row (boxes first)

    @property
    def count(self) -> int:
        return len(self.box_index) + len(self.circle_index)

    @classmethod
    def from_obstacles(cls, obstacles: tuple[Obstacle, ...]) -> ObstacleArrays:
        boxes = [(i, o) for i, o in enumerate(obstacles) if o.shape == "box"]
        circles = [(i, o) for i, o in enumerate(obstacles) if o.shape == "circle"]
        box_cos = np.array([math.cos(o.yaw) for _, o in boxes], dtype=float)
        box_sin = np.array([math.sin(o.yaw) for _, o in boxes], dtype=float)
        box_center = np.array([(o.x, o.y) for _, o in boxes], dtype=float).reshape(-1, 2)
        rotation = np.concatenate(
            [np.stack([box_cos, box_sin], axis=1), np.stack([-box_sin, box_cos], axis=1)]
        ).reshape(-1, 2)
        half = np.array([(o.length / 2, o.width / 2) for _, o in boxes], dtype=float).reshape(-1, 2)
        return cls(
            box_index=np.array([i for i, _ in boxes], dtype=np.int64),
            box_rotation=rotation,
            box_offset=np.einsum("ij,ij->i", rotation, np.concatenate([box_center, box_center])),
            box_half_flat=np.concatenate([half[:, 0], half[:, 1]]),
            circle_index=np.array([i for i, _ in circles], dtype=np.int64),
            circle_center=np.array([(o.x, o.y) for _, o in circles], dtype=float).reshape(-1, 2),
            circle_radius=np.array([o.length / 2 for _, o in circles], dtype=float),
            column_index=np.array([i for i, _ in boxes + circles], dtype=np.int64),
        )


def ray_directions(rays: int) -> FloatArray:
    """Unit directions of ``rays`` rays relative to the heading, ray 0 straight ahead, CCW."""
    angles = np.arange(rays) * (2 * math.pi / rays)
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def cast_rays(
    arrays: ObstacleArrays,
    pose: Pose,
    directions: FloatArray,
    max_range: float,
) -> tuple[FloatArray, IntArray, float]:
    """Cast rays from ``pose`` against every obstacle.

    ``directions`` are the rays' unit vectors relative to the heading, shape
    (R, 2) (see :func:`ray_directions`). Returns per-ray distances (``max_range``
    where nothing is hit within range), the index of the hit obstacle in the
    scene's obstacle tuple (:data:`NO_HIT` where none), and the sensor's
    :func:`clearance`, which falls out of the same arithmetic. A sensor inside
    an obstacle reads 0 on every ray.

    Boxes use the slab method in each box's frame, circles the ray-circle
    quadratic; both run as a few whole-array operations on (obstacle, ray)
    arrays, rays along the contiguous axis so numpy's inner loops run over all
    rays at once (this is the env's hot path: see benchmarks/README.md).
    """
    n_rays = directions.shape[0]
    if arrays.count == 0:
        return np.full(n_rays, max_range), np.full(n_rays, NO_HIT, dtype=np.int64), math.inf
    ch, sh = math.cos(pose.yaw), math.sin(pose.yaw)
    world = np.array([[ch, -sh], [sh, ch]]) @ directions.T  # rays in the world frame, (2, R)
    rows = []
    nearest_surface = math.inf
    if len(arrays.box_index):
        sensor = _sensor_in_box_frames(arrays, pose.x, pose.y)
        rows.append(_box_hits(arrays, sensor, world))
        nearest_surface = _box_clearance(arrays, sensor)
    if len(arrays.circle_index):
        offset = np.array([pose.x, pose.y]) - arrays.circle_center  # (nc, 2)
        rows.append(_circle_hits(arrays, offset, world))
        nearest_surface = min(nearest_surface, _circle_clearance(arrays, offset))
    hit_distance = rows[0] if len(rows) == 1 else np.concatenate(rows)  # (obstacles, R)
    nearest = np.argmin(hit_distance, axis=0)
    distance = hit_distance.min(axis=0)
    in_range = distance < max_range
    return (
        np.where(in_range, distance, max_range),
        np.where(in_range, arrays.column_index[nearest], NO_HIT),
        nearest_surface,
    )


def clearance(arrays: ObstacleArrays, x: float, y: float) -> float:
    """Signed distance from point (x, y) to the nearest obstacle (negative inside); inf if none."""
    nearest = math.inf
    if len(arrays.box_index):
        nearest = _box_clearance(arrays, _sensor_in_box_frames(arrays, x, y))
    if len(arrays.circle_index):
        offset = np.array([x, y]) - arrays.circle_center
        nearest = min(nearest, _circle_clearance(arrays, offset))
    return nearest


def _sensor_in_box_frames(arrays: ObstacleArrays, x: float, y: float) -> FloatArray:
    """The point in every box's frame: x coordinates of all boxes, then y, shape (2 nb,)."""
    sensor: FloatArray = arrays.box_rotation @ np.array([x, y]) - arrays.box_offset
    return sensor


def _box_hits(arrays: ObstacleArrays, sensor: FloatArray, world: FloatArray) -> FloatArray:
    """Per-ray entry distance into each box (inf on a miss), shape (nb, R)."""
    # x slab rows of every box, then y slab rows, (2 nb, R): |x| <= hx and |y| <= hy
    local = arrays.box_rotation @ world
    with np.errstate(divide="ignore", invalid="ignore"):
        low = (-arrays.box_half_flat - sensor)[:, None] / local
        high = (arrays.box_half_flat - sensor)[:, None] / local
    entry, leave = np.fmin(low, high), np.fmax(low, high)
    nb = len(arrays.box_index)
    t_near = np.maximum(np.fmax(entry[:nb], entry[nb:]), 0.0)
    t_far = np.fmin(leave[:nb], leave[nb:])
    # a hit needs t_near <= t_far and t_far >= 0; with t_near clamped at 0 one test covers both
    return np.where(t_near <= t_far, t_near, np.inf)


def _box_clearance(arrays: ObstacleArrays, sensor: FloatArray) -> float:
    excess = np.abs(sensor) - arrays.box_half_flat
    nb = len(arrays.box_index)
    qx, qy = excess[:nb], excess[nb:]
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
    inside = np.minimum(np.maximum(qx, qy), 0.0)
    return float(np.min(outside + inside))


def _circle_hits(arrays: ObstacleArrays, offset: FloatArray, world: FloatArray) -> FloatArray:
    """Per-ray entry distance into each circle (inf on a miss, 0 from inside), shape (nc, R)."""
    b = offset @ world  # projection of the centre offset on each ray, (nc, R)
    c = (offset * offset).sum(axis=1) - arrays.circle_radius**2
    with np.errstate(invalid="ignore"):
        t = -(b + np.sqrt(b * b - c[:, None]))  # nan where the ray's line misses the circle
    t = np.where(t >= 0, t, np.inf)
    if np.any(c <= 0):  # sensor inside a circle: every ray starts inside it
        t[c <= 0] = 0.0
    return t


def _circle_clearance(arrays: ObstacleArrays, offset: FloatArray) -> float:
    return float(np.min(np.hypot(offset[:, 0], offset[:, 1]) - arrays.circle_radius))
