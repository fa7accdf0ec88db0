"""Top-down matplotlib rendering in the style of the paper's example scenes (Fig. 6).

Robot: black triangle along its heading; obstacles: grey footprints; goal: a
green dot; optionally the min-pooled lidar rays (the shortest ray of each
sector) coloured by a per-sector value such as g*; 1 m ticks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon
from numpy.typing import NDArray

from study.nav.geometry import FloatArray, Pose, Scene
from study.nav.sensing import pooled_ray_index
from study.nav.settings import NavSettings
from study.nav.world import World

RAY_CMAP = "viridis"


def draw_scene(
    ax: Axes,
    scene: Scene,
    pose: Pose | None = None,
    *,
    settings: NavSettings,
    sector_values: Sequence[float] | FloatArray | None = None,
    path: Sequence[Pose] | None = None,
    label_obstacles: bool = False,
    outline_widths: dict[str, float] | None = None,
    add_colorbar: bool = True,
) -> None:
    """Draw ``scene`` with the robot at ``pose`` (its start if omitted) onto ``ax``."""
    pose = pose or scene.start
    for obstacle in scene.obstacles:
        width = 0.6 + 4.0 * (outline_widths or {}).get(obstacle.id, 0.0)
        edge = "black" if outline_widths else "dimgrey"
        patch: Circle | Polygon
        if obstacle.shape == "circle":
            patch = Circle((obstacle.x, obstacle.y), obstacle.length / 2)
        else:
            patch = Polygon(obstacle.corners(), closed=True)
        patch.set(facecolor="grey", edgecolor=edge, linewidth=width, zorder=2)
        ax.add_patch(patch)
        if label_obstacles:
            ax.annotate(
                f"{obstacle.id}\n{obstacle.semantic_class}",
                (obstacle.x, obstacle.y),
                ha="center",
                va="center",
                fontsize=6,
                color="white",
                zorder=5,
            )
    if path:
        ax.plot([p.x for p in path], [p.y for p in path], color="black", lw=0.8, ls=":", zorder=3)
    ax.plot(*scene.goal, "o", color="green", markersize=8, zorder=4)
    if sector_values is not None:
        _draw_pooled_rays(ax, scene, pose, np.asarray(sector_values, float), settings, add_colorbar)
    ax.add_patch(Polygon(_robot_triangle(pose, settings.robot.radius_m), color="black", zorder=6))
    ax.set_aspect("equal")
    _one_metre_ticks(ax, scene, pose)


def _draw_pooled_rays(
    ax: Axes,
    scene: Scene,
    pose: Pose,
    values: FloatArray,
    settings: NavSettings,
    add_colorbar: bool,
) -> None:
    scan = World(scene, settings).scan(pose)
    rays = pooled_ray_index(scan.distances, settings.lidar.sectors)
    angles = pose.yaw + rays * (2 * math.pi / settings.lidar.rays)
    ends = np.stack(
        [
            pose.x + scan.distances[rays] * np.cos(angles),
            pose.y + scan.distances[rays] * np.sin(angles),
        ],
        axis=1,
    )
    segments = [[(pose.x, pose.y), tuple(end)] for end in ends]
    lines = LineCollection(segments, cmap=RAY_CMAP, linewidths=2.0, zorder=3)
    lines.set_array(values)
    lines.set_clim(0.0, 1.0)
    ax.add_collection(lines)
    if add_colorbar:
        ax.figure.colorbar(lines, ax=ax, fraction=0.04, pad=0.02, label="$g^*$")


def _robot_triangle(pose: Pose, radius: float) -> FloatArray:
    angles = pose.yaw + np.array([0.0, 2.5, -2.5])
    scale = np.array([1.4, 1.0, 1.0]) * radius
    return np.stack([pose.x + scale * np.cos(angles), pose.y + scale * np.sin(angles)], axis=1)


def _one_metre_ticks(ax: Axes, scene: Scene, pose: Pose) -> None:
    xs = [pose.x, scene.goal[0]] + [o.x for o in scene.obstacles]
    ys = [pose.y, scene.goal[1]] + [o.y for o in scene.obstacles]
    pad = 1.5
    x0, x1 = math.floor(min(xs) - pad), math.ceil(max(xs) + pad)
    y0, y1 = math.floor(min(ys) - pad), math.ceil(max(ys) + pad)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xticks(range(x0, x1 + 1))
    ax.set_yticks(range(y0, y1 + 1))
    ax.tick_params(labelbottom=False, labelleft=False, length=2)
    ax.grid(True, lw=0.3, alpha=0.4)


def scene_figure(scene: Scene, pose: Pose | None = None, **kwargs: object) -> Figure:
    """A new figure holding one :func:`draw_scene` panel."""
    fig, ax = plt.subplots(figsize=(4.5, 4.5), constrained_layout=True)
    draw_scene(ax, scene, pose, **kwargs)  # type: ignore[arg-type]
    return fig


def scene_to_rgb(scene: Scene, pose: Pose, settings: NavSettings) -> NDArray[np.uint8]:
    """Render to an RGB array (the env's ``rgb_array`` mode)."""
    fig = scene_figure(scene, pose, settings=settings)
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]
    plt.close(fig)
    return rgb
