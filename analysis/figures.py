"""The paper's ranking and survey figures, and saving figures as PDF and PNG.

The attribution distribution and example scenes are drawn by
:mod:`study.xai.figures` (shared with the xai package's own figures); this
module feeds them recorded steps. Every function returns a matplotlib
:class:`~matplotlib.figure.Figure`; :func:`save_figure` writes it as PDF
(vector, TrueType text, searchable) and PNG.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pyarrow as pa
from matplotlib.figure import Figure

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
    """Bars of mean tau per condition with SD error bars (the paper's ranking figure).

    A condition without data (a pilot) keeps its place on the axis, marked "no data".
    """
    fig, ax = plt.subplots(figsize=(4.2, 3.0), constrained_layout=True)
    names = by_condition["condition"].tolist()
    x = np.arange(len(names))
    ax.set_xticks(x, names)
    for position in x[by_condition["M"].isna().to_numpy()]:
        ax.text(position, 0.05, "no data", ha="center", va="bottom", fontsize=8, color="0.3")
    ax.bar(
        x,
        by_condition["M"].fillna(0.0),
        yerr=by_condition["SD"],
        capsize=4,
        color=[CONDITION_COLOURS.get(n, "grey") for n in names],
        edgecolor="black",
        lw=0.6,
    )
    ax.set_ylabel("Kendall's τ (M, SD)")
    ax.set_xlabel("condition")
    ax.axhline(0.0, color="black", lw=0.6)
    lowest = (by_condition["M"] - by_condition["SD"].fillna(0.0)).min()
    ax.set_ylim(min(-0.1, float(lowest) - 0.05 if np.isfinite(lowest) else -0.1), 1.0)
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


def step_vectors(steps: pa.Table, column: str) -> np.ndarray:
    """A fixed-length ``list<>`` column of the steps table as one ``(n_steps, k)`` array."""
    values = steps.column(column).combine_chunks()
    if not len(values):
        return np.zeros((0, 0), np.float32)
    return values.flatten().to_numpy().reshape(len(values), -1)


def _initials(text: str) -> str:
    """``Totally disagree`` -> ``T.D.`` (the paper's axis labels)."""
    return "".join(word[0].upper() + "." for word in text.split())
