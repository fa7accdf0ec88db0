"""The contact sheet of a scenario file: every scenario top-down, one page per set.

Each panel reuses :func:`study.nav.render.draw_scene`: the robot (black
triangle) at its start, the expected drive (dotted) to the halt, the goal
(green), obstacles labelled id and class with the expected importance as
outline width; this module adds the observer (blue dot) and its field of view
(blue wedge) and a title with the expected ranking.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.patches import Wedge

from study.design.scenario_file import Scenario, ScenarioSet
from study.nav.render import draw_scene
from study.protocol import default_nav_settings

COLUMNS = 4
ROWS = 3
VIEW_LENGTH_M = 2.0
PAGE_INCHES = (16.5, 11.7)  # A3 landscape: 12 panels stay legible
PNG_DPI = 80


def draw_scenario(ax: Axes, scenario: Scenario, fov_deg: float) -> None:
    """One panel: the scene, its expected drive and importance, the observer and its view."""
    expected = scenario.expected
    ids = scenario.scene.obstacle_ids
    draw_scene(
        ax,
        scenario.scene,
        settings=default_nav_settings(),
        path=expected.path,
        label_obstacles=True,
        outline_widths=dict(zip(ids, expected.importance, strict=True)),
        add_colorbar=False,
    )
    observer = scenario.observer
    heading = math.degrees(observer.yaw)
    ax.add_patch(
        Wedge(
            (observer.x, observer.y),
            VIEW_LENGTH_M,
            heading - fov_deg / 2,
            heading + fov_deg / 2,
            color="tab:blue",
            alpha=0.18,
            zorder=1,
        )
    )
    ax.plot(observer.x, observer.y, "o", color="tab:blue", markersize=6, zorder=6)
    _include_observer(ax, scenario)
    kind = "training" if scenario.set_index is None else f"set {scenario.set_index}"
    ax.set_title(
        f"{scenario.id} ({kind}): {' > '.join(expected.ranking)}\n"
        f"min gap {expected.min_gap:.2f}, ties {expected.ties}{_stability_text(scenario)}",
        fontsize=7,
    )


def _stability_text(scenario: Scenario) -> str:
    """``; kept: halt 26/26, start 4/6`` (perturbations keeping the full ranking), or nothing."""
    if scenario.stability is None:
        return ""
    parts = []
    for name, result in (("halt", scenario.stability.halt), ("start", scenario.stability.start)):
        kept = round(result.ranking_kept * result.perturbations)
        parts.append(f"{name} {kept}/{result.perturbations}")
    return "; ranking kept: " + ", ".join(parts)


def _include_observer(ax: Axes, scenario: Scenario) -> None:
    """Widen the 1 m grid so the observer is on the panel."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    ox, oy = scenario.observer.x, scenario.observer.y
    x0, x1 = math.floor(min(x0, ox - 0.5)), math.ceil(max(x1, ox + 0.5))
    y0, y1 = math.floor(min(y0, oy - 0.5)), math.ceil(max(y1, oy + 0.5))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xticks(np.arange(x0, x1 + 1))
    ax.set_yticks(np.arange(y0, y1 + 1))


def page_groups(scenarios: ScenarioSet) -> list[tuple[str, Sequence[Scenario]]]:
    """What each page of the sheet holds: training first, then each set, 12 panels a page."""
    groups: list[tuple[str, Sequence[Scenario]]] = [("training", scenarios.training)]
    for number, ids in enumerate(scenarios.sets, start=1):
        groups.append((f"set {number}", [scenarios.by_id(i) for i in ids]))
    return [
        (name, members[start : start + COLUMNS * ROWS])
        for name, members in groups
        for start in range(0, len(members), COLUMNS * ROWS)
    ]


def draw_page(name: str, chunk: Sequence[Scenario], fov_deg: float) -> Figure:
    """One page of panels."""
    fig, axes = plt.subplots(ROWS, COLUMNS, figsize=PAGE_INCHES, constrained_layout=True)
    for ax, scenario in zip(axes.flat, chunk, strict=False):
        draw_scenario(ax, scenario, fov_deg)
    for ax in list(axes.flat)[len(chunk) :]:
        ax.axis("off")
    fig.suptitle(
        f"{name}: start (black), drive to the halt (dotted), goal (green), observer and "
        f"its {fov_deg:g} deg view (blue); outline width = expected importance; "
        "ranking kept: perturbations of the halt / start pose keeping the full ranking",
        fontsize=9,
    )
    return fig


def sheet_pages(scenarios: ScenarioSet) -> list[Figure]:
    """Figures of the contact sheet: training first, then one page per set."""
    return [draw_page(name, chunk, scenarios.fov_deg) for name, chunk in page_groups(scenarios)]


def write_sheet(
    scenarios: ScenarioSet,
    path: Path,
    *,
    png: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Write the contact sheet PDF (and ``<stem>-<page>.png`` if ``png``); returns its pages.

    Pages are drawn and written one at a time; ``progress(done, total)`` is
    called after each.
    """
    groups = page_groups(scenarios)
    with PdfPages(path) as pdf:
        for number, (name, chunk) in enumerate(groups, start=1):
            fig = draw_page(name, chunk, scenarios.fov_deg)
            pdf.savefig(fig)
            if png:
                fig.savefig(path.with_name(f"{path.stem}-{number}.png"), dpi=PNG_DPI)
            plt.close(fig)
            if progress is not None:
                progress(number, len(groups))
    return len(groups)
