"""Obstacles, scenes and the vectorised geometry of the 2-D world.

World frame: metres, angles counter-clockwise with 0 along +x. An obstacle is
an oriented rectangle (``box``) or a ``circle``; a :class:`Scene` is a robot
start pose, a goal and the obstacles. :class:`ObstacleArrays` holds a scene's
obstacles as numpy arrays so that ray casting and clearance run without a
Python loop over rays.
"""

from __future__ import annotations

import math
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
            "start": {"x": self.start.x, "y": self.start.y, "yaw": self.start.yaw},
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
    return value  # type: ignore[no-any-return]


@dataclass(frozen=True)
class ObstacleArrays:
    """A scene's obstacles as arrays, boxes and circles apart.

    ``box_index`` and ``circle_index`` give each row's position in the scene's
    obstacle tuple, so casts report hits by that position.
    """

    box_index: IntArray
    box_center: FloatArray  # (nb, 2)
    box_cos: FloatArray  # (nb,)
    box_sin: FloatArray
    box_half: FloatArray  # (nb, 2)
    circle_index: IntArray
    circle_center: FloatArray  # (nc, 2)
    circle_radius: FloatArray  # (nc,)

    @property
    def count(self) -> int:
        return len(self.box_index) + len(self.circle_index)

    @classmethod
    def from_obstacles(cls, obstacles: tuple[Obstacle, ...]) -> ObstacleArrays:
        boxes = [(i, o) for i, o in enumerate(obstacles) if o.shape == "box"]
        circles = [(i, o) for i, o in enumerate(obstacles) if o.shape == "circle"]
        return cls(
            box_index=np.array([i for i, _ in boxes], dtype=np.int64),
            box_center=np.array([(o.x, o.y) for _, o in boxes], dtype=float).reshape(-1, 2),
            box_cos=np.array([math.cos(o.yaw) for _, o in boxes], dtype=float),
            box_sin=np.array([math.sin(o.yaw) for _, o in boxes], dtype=float),
            box_half=np.array([(o.length / 2, o.width / 2) for _, o in boxes], dtype=float).reshape(
                -1, 2
            ),
            circle_index=np.array([i for i, _ in circles], dtype=np.int64),
            circle_center=np.array([(o.x, o.y) for _, o in circles], dtype=float).reshape(-1, 2),
            circle_radius=np.array([o.length / 2 for _, o in circles], dtype=float),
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
) -> tuple[FloatArray, IntArray]:
    """Cast rays from ``pose`` against every obstacle.

    ``directions`` are the rays' unit vectors relative to the heading, shape
    (R, 2) (see :func:`ray_directions`). Returns per-ray distances (``max_range``
    where nothing is hit within range) and the index of the hit obstacle in the
    scene's obstacle tuple (:data:`NO_HIT` where none). A sensor inside an
    obstacle reads 0 on every ray that starts inside it.
    """
    n_rays = directions.shape[0]
    hit_distance = np.full((n_rays, arrays.count), np.inf)
    ox, oy = pose.x, pose.y
    ch, sh = math.cos(pose.yaw), math.sin(pose.yaw)
    if len(arrays.box_index):
        # Rotate the heading-relative rays and the sensor into each box's frame,
        # then intersect with the axis-aligned slabs |x| <= hx, |y| <= hy.
        cos_rel = ch * arrays.box_cos + sh * arrays.box_sin  # cos(heading - yaw_b)
        sin_rel = sh * arrays.box_cos - ch * arrays.box_sin
        local = directions @ np.concatenate(
            [np.stack([cos_rel, -sin_rel]), np.stack([sin_rel, cos_rel])], axis=1
        )
        nb = len(arrays.box_index)
        dx, dy = local[:, :nb], local[:, nb:]
        rx, ry = ox - arrays.box_center[:, 0], oy - arrays.box_center[:, 1]
        px = arrays.box_cos * rx + arrays.box_sin * ry
        py = -arrays.box_sin * rx + arrays.box_cos * ry
        hx, hy = arrays.box_half[:, 0], arrays.box_half[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_x, inv_y = 1.0 / dx, 1.0 / dy
            ax, bx = (-hx - px) * inv_x, (hx - px) * inv_x
            ay, by = (-hy - py) * inv_y, (hy - py) * inv_y
        t_near = np.fmax(np.fmin(ax, bx), np.fmin(ay, by))
        t_far = np.fmin(np.fmax(ax, bx), np.fmax(ay, by))
        hit = (t_near <= t_far) & (t_far >= 0)
        hit_distance[:, arrays.box_index] = np.where(hit, np.maximum(t_near, 0.0), np.inf)
    if len(arrays.circle_index):
        world = directions @ np.array([[ch, sh], [-sh, ch]])
        offset = np.array([ox, oy]) - arrays.circle_center  # (nc, 2)
        b = world @ offset.T  # (R, nc): projection of the offset on each ray
        c = np.einsum("ij,ij->i", offset, offset) - arrays.circle_radius**2
        disc = b * b - c
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        inside = c <= 0
        hit = (disc >= 0) & ((t >= 0) | inside)
        hit_distance[:, arrays.circle_index] = np.where(hit, np.where(inside, 0.0, t), np.inf)
    if arrays.count == 0:
        return np.full(n_rays, max_range), np.full(n_rays, NO_HIT, dtype=np.int64)
    nearest = np.argmin(hit_distance, axis=1)
    distance = hit_distance[np.arange(n_rays), nearest]
    in_range = distance < max_range
    return np.where(in_range, distance, max_range), np.where(in_range, nearest, NO_HIT)


def clearance(arrays: ObstacleArrays, x: float, y: float) -> float:
    """Signed distance from point (x, y) to the nearest obstacle (negative inside); inf if none."""
    nearest = math.inf
    if len(arrays.box_index):
        rx, ry = x - arrays.box_center[:, 0], y - arrays.box_center[:, 1]
        qx = np.abs(arrays.box_cos * rx + arrays.box_sin * ry) - arrays.box_half[:, 0]
        qy = np.abs(-arrays.box_sin * rx + arrays.box_cos * ry) - arrays.box_half[:, 1]
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        inside = np.minimum(np.maximum(qx, qy), 0.0)
        nearest = min(nearest, float(np.min(outside + inside)))
    if len(arrays.circle_index):
        centre_distance = np.hypot(x - arrays.circle_center[:, 0], y - arrays.circle_center[:, 1])
        nearest = min(nearest, float(np.min(centre_distance - arrays.circle_radius)))
    return nearest
