"""The paper's figures from analysed data: ranking, survey, attribution distribution, scenes.

Every function returns a matplotlib :class:`~matplotlib.figure.Figure`;
:func:`save_figure` writes it as PDF (vector, TrueType text, searchable) and PNG.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pyarrow as pa
from matplotlib.figure import Figure

from study.nav.geometry import Pose, Scene
from study.protocol import LikertScale

CONDITION_COLOURS = {
    "None": "#9e9e9e",
    "XAI": "#1f77b4",
    "Lidar": "#2ca02c",
    "XAI+Lidar": "#9467bd",
}
PNG_DPI = 200


def save_figure(fig: Figure, stem: Path) -> list[Path]:
    """Write ``stem.pdf`` and ``stem.png``, close the figure, return both paths."""
    paths = [stem.with_suffix(".pdf"), stem.with_suffix(".png")]
    with plt.rc_context({"pdf.fonttype": 42}):
        fig.savefig(paths[0])
        fig.savefig(paths[1], dpi=PNG_DPI)
    plt.close(fig)
    return paths


def ranking_figure(by_condition: pd.DataFrame) -> Figure:
    """Bars of mean tau per condition with SD error bars (the paper's ranking figure)."""
    fig, ax = plt.subplots(figsize=(4.2, 3.0), constrained_layout=True)
    names = by_condition["condition"].tolist()
    ax.bar(
        names,
        by_condition["M"],
        yerr=by_condition["SD"],
        capsize=4,
        color=[CONDITION_COLOURS.get(n, "grey") for n in names],
        edgecolor="black",
        lw=0.6,
    )
    ax.set_ylabel("Kendall's τ (M, SD)")
    ax.set_xlabel("condition")
    ax.axhline(0.0, color="black", lw=0.6)
    ax.set_ylim(min(-0.1, float((by_condition["M"] - by_condition["SD"]).min()) - 0.05), 1.0)
    ax.set_title("Object ranking performance")
    return fig


def survey_figure(
    items: pd.DataFrame, scale: LikertScale, reverse_coded: tuple[str, ...]
) -> Figure:
    """Mean raw answer per item and condition with SE error bars on the Likert axis."""
    conditions = (
        list(items["condition"].cat.categories)
        if hasattr(items["condition"], "cat")
        else sorted(items["condition"].unique())
    )
    item_ids = sorted(items["item"].unique(), key=lambda s: (len(s), s))
    fig, ax = plt.subplots(figsize=(7.0, 3.2), constrained_layout=True)
    width = 0.8 / max(len(conditions), 1)
    x = np.arange(len(item_ids))
    for k, condition in enumerate(conditions):
        rows = items[items["condition"] == condition].set_index("item").reindex(item_ids)
        ax.bar(
            x + (k - (len(conditions) - 1) / 2) * width,
            rows["M"] - scale.min,
            width,
            bottom=scale.min,
            yerr=rows["SE"],
            capsize=2,
            label=condition,
            color=CONDITION_COLOURS.get(condition),
            edgecolor="black",
            lw=0.4,
        )
    ax.set_xticks(x, [f"{i} (r)" if i in reverse_coded else i for i in item_ids])
    ax.set_ylim(scale.min, scale.max)
    labels = {label.value: label.text for label in scale.labels}
    ticks = list(range(scale.min, scale.max + 1))
    ax.set_yticks(ticks, [f"{t} {_initials(labels[t])}" if t in labels else str(t) for t in ticks])
    ax.set_ylabel("answer (M, SE)")
    ax.legend(
        ncols=len(conditions),
        fontsize=7,
        loc="upper center",
        bbox_to_anchor=(0.5, 1.14),
        frameon=False,
    )
    return fig


def attribution_distribution_figure(g: np.ndarray, g_star: np.ndarray, n_lidar: int) -> Figure:
    """(a) raw gradients of the lidar (blue) and goal (red) entries, log counts; (b) g*."""
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(7.0, 2.8), constrained_layout=True)
    lidar, goal = g[:, :n_lidar].ravel(), g[:, n_lidar:].ravel()
    bins = np.linspace(
        float(min(lidar.min(), goal.min(), 0)), float(max(lidar.max(), goal.max(), 0)), 60
    )
    ax_a.hist(lidar, bins=bins, color="tab:blue", alpha=0.7, label="lidar $g$")
    ax_a.hist(goal, bins=bins, color="tab:red", alpha=0.7, label="goal $g$")
    ax_a.set_yscale("log")
    ax_a.set_xlabel("raw gradient $g$ (m/s per state unit)")
    ax_a.set_ylabel("count")
    ax_a.legend(fontsize=7)
    ax_a.set_title("a", loc="left", fontweight="bold")
    ax_b.hist(g_star.ravel(), bins=np.linspace(0, 1, 41), color="tab:blue")
    ax_b.set_xlabel("normalised attribution $g^*$")
    ax_b.set_title("b", loc="left", fontweight="bold")
    return fig


def step_vectors(steps: pa.Table, column: str) -> np.ndarray:
    """A fixed-length ``list<>`` column of the steps table as one ``(n_steps, k)`` array."""
    values = steps.column(column).combine_chunks()
    flat = values.flatten().to_numpy(zero_copy_only=False)
    return flat.reshape(len(values), -1) if len(values) else flat.reshape(0, 0)


def robot_frame(scene: Scene, pose: Pose) -> tuple[Scene, Pose]:
    """``scene`` rotated about the robot so that it faces +x (right), as in the paper's scenes."""
    c, s = math.cos(-pose.yaw), math.sin(-pose.yaw)

    def turn(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - pose.x, y - pose.y
        return pose.x + c * dx - s * dy, pose.y + s * dx + c * dy

    obstacles = tuple(
        replace(o, x=turn(o.x, o.y)[0], y=turn(o.x, o.y)[1], yaw=o.yaw - pose.yaw)
        for o in scene.obstacles
    )
    start = Pose(*turn(scene.start.x, scene.start.y), scene.start.yaw - pose.yaw)
    turned = Scene(start=start, goal=turn(*scene.goal), obstacles=obstacles, id=scene.id)
    return turned, Pose(pose.x, pose.y, 0.0)


def example_scenes_figure(
    scenes: list[tuple[Scene, Pose, np.ndarray, str]],
) -> Figure:
    """One panel per (scene, halt pose, g* of the halt step, title), robot facing right."""
    from study.nav.render import draw_scene

    n = len(scenes)
    fig, axes = plt.subplots(1, n, figsize=(2.6 * n, 2.9), constrained_layout=True, squeeze=False)
    for ax, (scene, pose, g_star, title) in zip(axes[0], scenes, strict=True):
        turned, facing_right = robot_frame(scene, pose)
        draw_scene(ax, turned, facing_right, sector_values=g_star, add_colorbar=False)
        ax.set_title(title, fontsize=8)
    mappable = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(0, 1))
    fig.colorbar(mappable, ax=axes[0].tolist(), fraction=0.03, label="$g^*$")
    return fig


def _initials(text: str) -> str:
    """``Totally disagree`` -> ``T.D.`` (the paper's axis labels)."""
    return "".join(word[0].upper() + "." for word in text.split())
