"""The paper's attribution figures from arrays: Fig. 5 (distribution) and Fig. 6 (example scenes).

Both functions take arrays (from :mod:`study.xai.sampling` or from recorded
steps) and return a matplotlib :class:`~matplotlib.figure.Figure`; saving is
the caller's business.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from study.nav.geometry import Pose, Scene
from study.nav.render import RAY_CMAP, draw_scene
from study.nav.settings import NavSettings

LIDAR_COLOUR = "tab:blue"
GOAL_COLOUR = "tab:red"


def attribution_distribution_figure(
    g_lidar: ArrayLike, g_goal: ArrayLike, g_star: ArrayLike, *, bins: int = 60
) -> Figure:
    """Paper Fig. 5: (a) raw lidar (blue) and goal (red) attributions, log counts; (b) ``g*``.

    Parameters
    ----------
    g_lidar
        Raw lidar attributions, any shape (e.g. (N, 15)), in m/s per state unit.
    g_goal
        Raw goal attributions, any shape (e.g. (N, 2)), same unit.
    g_star
        Normalised lidar attributions, any shape, in [0, 1].
    bins
        Bins per histogram; panel (a) shares its bin edges between lidar and goal.
    """
    lidar = np.asarray(g_lidar, dtype=float).ravel()
    goal = np.asarray(g_goal, dtype=float).ravel()
    star = np.asarray(g_star, dtype=float).ravel()
    fig = Figure(figsize=(7.0, 2.8), layout="constrained")
    ax_raw, ax_star = fig.subplots(1, 2)
    both = np.concatenate([lidar, goal])
    edges = np.histogram_bin_edges(both if both.size else [0.0, 1.0], bins=bins)
    ax_raw.hist(
        lidar, bins=edges, color=LIDAR_COLOUR, alpha=0.75, label=f"lidar $L$ ({lidar.size:,})"
    )
    ax_raw.hist(goal, bins=edges, color=GOAL_COLOUR, alpha=0.75, label=f"goal $G$ ({goal.size:,})")
    ax_raw.set_yscale("log")
    ax_raw.set_xlabel(r"raw attribution $g$ (m/s per state unit)")
    ax_raw.set_ylabel("count")
    ax_raw.set_title("a)", loc="left")
    ax_raw.legend(frameon=False, fontsize=8)
    ax_star.hist(star, bins=np.linspace(0.0, 1.0, bins + 1), color=LIDAR_COLOUR, alpha=0.75)
    ax_star.set_xlim(0.0, 1.0)
    ax_star.set_xlabel(r"post-processed attribution $g^*$")
    ax_star.set_ylabel("count")
    ax_star.set_title("b)", loc="left")
    return fig


@dataclass(frozen=True)
class ExamplePanel:
    """One example scene: the robot at ``pose`` in ``scene`` with its sector scores ``g_star``.

    ``importance`` (per obstacle, in the scene's obstacle order) is drawn as
    the outline width, as the headset does; omit it for the paper's look.
    """

    scene: Scene
    pose: Pose
    g_star: NDArray[np.floating]
    title: str = ""
    importance: NDArray[np.floating] | None = None


def example_scene_figure(
    panels: Sequence[ExamplePanel],
    *,
    settings: NavSettings,
    columns: int | None = None,
    label_obstacles: bool = False,
) -> Figure:
    """Paper Fig. 6: top-down scenes with the 15 min-pooled rays coloured by ``g*``.

    The robot is a black triangle, obstacles grey, the goal a green dot, ticks
    1 m apart (:func:`study.nav.render.draw_scene`); one shared colour bar.
    """
    if not panels:
        raise ValueError("example_scene_figure needs at least one panel")
    columns = columns or min(len(panels), 2)
    rows = math.ceil(len(panels) / columns)
    fig = Figure(figsize=(3.2 * columns + 0.6, 3.2 * rows), layout="constrained")
    axes: list[Axes] = list(fig.subplots(rows, columns, squeeze=False).ravel())
    for index, (ax, panel) in enumerate(zip(axes, panels, strict=False)):
        widths = None
        if panel.importance is not None:
            widths = dict(zip(panel.scene.obstacle_ids, map(float, panel.importance), strict=True))
        draw_scene(
            ax,
            panel.scene,
            panel.pose,
            sector_values=np.asarray(panel.g_star, dtype=float),
            settings=settings,
            outline_widths=widths,
            label_obstacles=label_obstacles,
            add_colorbar=False,
        )
        letter = f"{chr(ord('a') + index)})"
        ax.set_title(f"{letter} {panel.title}".strip(), loc="left", fontsize=9)
    aspect = _share_one_metre_view(axes[: len(panels)])
    fig.set_size_inches(3.2 * columns + 0.6, 3.2 * aspect * rows + 0.4)
    for ax in axes[len(panels) :]:
        ax.set_axis_off()
    colours = ScalarMappable(norm=Normalize(0.0, 1.0), cmap=RAY_CMAP)
    fig.colorbar(colours, ax=axes[: len(panels)], shrink=0.8, label="$g^*$")
    return fig


def _share_one_metre_view(axes: Sequence[Axes]) -> float:
    """Give every panel the union of their views (1 m looks alike in each); returns height/width."""
    x0 = min(ax.get_xlim()[0] for ax in axes)
    x1 = max(ax.get_xlim()[1] for ax in axes)
    y0 = min(ax.get_ylim()[0] for ax in axes)
    y1 = max(ax.get_ylim()[1] for ax in axes)
    for ax in axes:
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_xticks(np.arange(math.ceil(x0), math.floor(x1) + 1))
        ax.set_yticks(np.arange(math.ceil(y0), math.floor(y1) + 1))
    return (y1 - y0) / (x1 - x0)


def stability_figure(
    scenario_ids: Sequence[str],
    halt_kept: ArrayLike,
    start_kept: ArrayLike,
    same_ranking_share: ArrayLike,
    *,
    halt_top_kept: ArrayLike | None = None,
    radius: Sequence[float | None] | None = None,
    radius_gate: float | None = None,
    title: str = "",
) -> Figure:
    """Per scenario: (a) share of halt-pose / start-pose perturbations keeping the full ranking
    (bars; dots: the top object), (b) share of consecutive drive steps with one full ranking,
    and with ``radius`` (c) the stability radius (cm and deg; a dashed line at ``radius_gate``).

    All arrays are aligned with ``scenario_ids``; shares in [0, 1].
    """
    ids = list(scenario_ids)
    x = np.arange(len(ids))
    rows = 2 if radius is None else 3
    fig = Figure(figsize=(max(7.0, 0.17 * len(ids) + 1.5), 2.5 * rows), layout="constrained")
    ax_kept, ax_flicker, *ax_radius = fig.subplots(rows, 1, sharex=True)
    width = 0.4
    ax_kept.bar(x - width / 2, halt_kept, width, color=LIDAR_COLOUR, label="halt pose moved")
    ax_kept.bar(x + width / 2, start_kept, width, color="tab:orange", label="start pose moved")
    if halt_top_kept is not None:
        ax_kept.plot(
            x - width / 2, halt_top_kept, "k.", markersize=3, label="halt: top object kept"
        )
    ax_kept.set_ylim(0, 1.05)
    ax_kept.set_ylabel("ranking kept")
    ax_kept.set_title("a) share of perturbations keeping the full ranking", loc="left", fontsize=9)
    ax_kept.legend(frameon=False, fontsize=7, ncol=3, loc="lower right", bbox_to_anchor=(1.0, 1.0))
    ax_flicker.bar(x, same_ranking_share, 0.7, color="tab:grey")
    ax_flicker.set_ylim(0, 1.05)
    ax_flicker.set_ylabel("same as step before")
    ax_flicker.set_title(
        "b) share of consecutive drive steps with one full ranking (1 = no flicker)",
        loc="left",
        fontsize=9,
    )
    if radius is not None:
        _radius_panel(ax_radius[0], x, radius, radius_gate)
    (ax_radius[0] if ax_radius else ax_flicker).set_xticks(x, ids, rotation=90, fontsize=6)
    if title:
        fig.suptitle(title, fontsize=8)
    return fig


def _radius_panel(
    ax: Axes, x: np.ndarray, radius: Sequence[float | None], gate: float | None
) -> None:
    values = np.array([np.nan if r is None else r for r in radius], dtype=float)
    ax.bar(x, values, 0.7, color="tab:purple")
    if gate is not None:
        label = f"generation gate {gate:g}"
        ax.axhline(gate, color="k", linestyle="--", linewidth=0.8, label=label)
        ax.legend(frameon=False, fontsize=7, loc="lower right", bbox_to_anchor=(1.0, 1.0))
    ax.set_ylim(0, 5.2)
    ax.set_ylabel("cm and deg")
    title = "c) stability radius: every halt grid up to it keeps the full ranking"
    ax.set_title(title, loc="left", fontsize=9)


def methods_figure(
    summaries: dict[str, dict[str, Any]], agreement: dict[tuple[str, str], dict[str, float]]
) -> Figure:
    """Attribution methods side by side: (a) stability and flicker shares, (b) pairwise agreement.

    ``summaries`` maps a method to :func:`study.xai.stability.summarise` output;
    ``agreement`` maps a method pair to :func:`study.xai.stability.ranking_agreement`.
    """
    methods = list(summaries)
    measures = [
        ("halt moved:\nranking kept", lambda s: 1 - s["halt_ranking_changed"]),
        ("halt moved:\ntop kept", lambda s: 1 - s["halt_top_changed"]),
        ("start moved:\nranking kept", lambda s: 1 - s["start_ranking_changed"]),
        ("consecutive steps:\nsame ranking", lambda s: s["same_ranking_share"]),
    ]
    fig = Figure(figsize=(9.0, 3.4), layout="constrained")
    ax_bars, ax_matrix = fig.subplots(1, 2, width_ratios=(1.6, 1))
    width = 0.8 / len(methods)
    x = np.arange(len(measures))
    for i, method in enumerate(methods):
        values = [value(summaries[method]) for _, value in measures]
        ax_bars.bar(x + (i - (len(methods) - 1) / 2) * width, values, width, label=method)
    ax_bars.set_xticks(x, [name for name, _ in measures], fontsize=7)
    ax_bars.set_ylim(0, 1.05)
    ax_bars.set_ylabel("share")
    ax_bars.set_title("a) stability and flicker", loc="left", fontsize=9)
    ax_bars.legend(frameon=False, fontsize=7)
    matrix = np.eye(len(methods))
    for (a, b), result in agreement.items():
        i, j = methods.index(a), methods.index(b)
        matrix[i, j] = matrix[j, i] = result["same_ranking"]
    ax_matrix.imshow(matrix, vmin=0, vmax=1, cmap="Greens")
    for i in range(len(methods)):
        for j in range(len(methods)):
            colour = "white" if matrix[i, j] > 0.6 else "black"
            ax_matrix.text(
                j, i, f"{matrix[i, j]:.2f}", ha="center", va="center", fontsize=8, color=colour
            )
    short = [m.replace("_", "\n") for m in methods]
    ax_matrix.set_xticks(range(len(methods)), short, fontsize=7)
    ax_matrix.set_yticks(range(len(methods)), short, fontsize=7)
    ax_matrix.set_title("b) same full ranking at the halt", loc="left", fontsize=9)
    return fig
