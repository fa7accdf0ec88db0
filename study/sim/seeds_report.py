"""The distribution of a simulated study's results over seeds, beside the paper's: text and figure.

:func:`distribution_markdown` tabulates :func:`study.sim.calibrate.seed_distribution`
per effect (the paper's dz and F, the pooled dz, the median and range over
seeds, how often significant) and counts the paper's decisions each seed
matches; :func:`seed_figure` draws each effect's dz at every seed beside the
paper's and the pooled dz.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from study.sim.targets import PAPER_F, PAPER_SIGNIFICANT, TARGETS_DZ, by_effect


def distribution_markdown(distribution: pd.DataFrame, pooled: pd.DataFrame) -> str:
    """The distribution over seeds as markdown: per effect, then the match counts."""
    seeds = distribution["seed"].nunique()
    lines = [
        f"Per effect over {seeds} seeds of the 24-participant study (F(1, 23) of the rmANOVA "
        "as the contrast's t squared; pooled: all seeds' participants together):",
        "",
        "| measure | effect | paper dz | pooled dz | dz median (range) | paper F | F median "
        "(range) | significant | paper |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    pooled_dz = by_effect(pooled, "dz")
    for (measure, effect), rows in distribution.groupby(["measure", "effect"], sort=False):
        key = (str(measure), str(effect))
        dz, f = rows["dz"], rows["F"]
        lines.append(
            f"| {measure} | {effect} | {TARGETS_DZ[key]:.2f} | {pooled_dz[key]:.2f} | "
            f"{dz.median():.2f} ({dz.min():.2f} to {dz.max():.2f}) | {PAPER_F[key]:.2f} | "
            f"{f.median():.2f} ({f.min():.2f}-{f.max():.2f}) | "
            f"{int((rows['p'] < 0.05).sum())} of {seeds} | "
            f"{'yes' if PAPER_SIGNIFICANT[key] else 'no'} |"
        )
    matches = distribution.groupby("seed")["matches"].sum().astype(int)
    counts: dict[int, int] = {}
    for value in matches:
        counts[int(value)] = counts.get(int(value), 0) + 1
    lines += [
        "",
        "Decisions (of 12) that match the paper's, per seed: "
        + ", ".join(
            f"{int(k)} at {int(v)} seed{'s' if v > 1 else ''}"
            for k, v in sorted(counts.items(), reverse=True)
        )
        + f"; median {float(matches.median()):g}.",
        "",
        "| seed | " + " | ".join(str(s) for s in matches.index) + " |",
        "| --- |" + " --- |" * len(matches),
        "| matches | " + " | ".join(str(int(m)) for m in matches) + " |",
    ]
    return "\n".join(lines) + "\n"


def seed_figure(distribution: pd.DataFrame, pooled: pd.DataFrame, stem: Path) -> list[Path]:
    """Per effect, the dz of every seed (dots), the pooled dz (bar) and the paper's (cross)."""
    import numpy as np
    from matplotlib.figure import Figure

    groups = list(distribution.groupby(["measure", "effect"], sort=False))
    effects = [(str(m), str(e)) for (m, e), _ in groups]
    pooled_dz = by_effect(pooled, "dz")
    fig = Figure(figsize=(7.0, 3.6), layout="constrained")
    ax = fig.subplots()
    rng = np.random.default_rng(0)  # horizontal jitter only, so that equal dz stay apart
    for i, (key, (_, rows)) in enumerate(zip(effects, groups, strict=True)):
        significant = rows["p"].to_numpy() < 0.05
        x = i + rng.uniform(-0.18, 0.18, len(rows))
        dz = rows["dz"].to_numpy()
        ax.plot(x[significant], dz[significant], "o", ms=3.5, color="black",
                label="a seed, p < .05" if i == 0 else None)  # fmt: skip
        ax.plot(x[~significant], dz[~significant], "o", ms=3.5, mfc="none", color="0.4",
                label="a seed, p >= .05" if i == 0 else None)  # fmt: skip
        ax.hlines(pooled_dz[key], i - 0.3, i + 0.3, color="tab:blue",
                  label="all seeds pooled" if i == 0 else "_nolegend_")  # fmt: skip
        ax.plot(i, TARGETS_DZ[key], "x", ms=9, mew=2, color="tab:red",
                label="the paper" if i == 0 else None)  # fmt: skip
    for boundary in range(3, len(effects), 3):
        ax.axvline(boundary - 0.5, color="0.85", lw=0.8)
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_xticks(range(len(effects)), [f"{m}\n{e}" for m, e in effects], fontsize=7)
    seeds = distribution["seed"].nunique()
    ax.set_ylabel(f"dz, {seeds} seeds of 24 participants")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.25), ncol=4, frameon=False)
    paths = [stem.with_suffix(".pdf"), stem.with_suffix(".png")]
    for path in paths:
        fig.savefig(path, dpi=150)
    return paths
