"""The attribution figures draw what they are given."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from study.protocol import default_nav_settings
from study.xai.figures import ExamplePanel, attribution_distribution_figure, example_scene_figure
from study.xai.sampling import study_like_scene


def test_distribution_figure_counts_every_value_and_logs_panel_a() -> None:
    rng = np.random.default_rng(0)
    g_lidar, g_goal = rng.normal(0, 0.01, (40, 15)), rng.normal(0, 0.002, (40, 2))
    g_star = rng.uniform(0, 1, (40, 15))
    fig = attribution_distribution_figure(g_lidar, g_goal, g_star, bins=20)
    assert isinstance(fig, Figure)
    raw, star = fig.axes
    assert raw.get_yscale() == "log" and star.get_yscale() == "linear"
    heights = [sum(p.get_height() for p in container) for container in raw.containers]
    assert heights == [600, 80]
    assert sum(p.get_height() for p in star.containers[0]) == 600
    assert [c.patches[0].get_facecolor()[:3] for c in raw.containers] == [
        pytest.approx((0.1216, 0.4667, 0.7059), abs=1e-3),  # tab:blue: lidar
        pytest.approx((0.8392, 0.1529, 0.1569), abs=1e-3),  # tab:red: goal
    ]


def test_example_scene_figure_colours_the_15_pooled_rays_by_g_star() -> None:
    scenes = [study_like_scene(0, episode) for episode in range(3)]
    values = [np.linspace(0, 1, 15), np.zeros(15), np.linspace(1, 0, 15)]
    panels = [ExamplePanel(s, s.start, v) for s, v in zip(scenes, values, strict=True)]
    fig = example_scene_figure(panels, settings=default_nav_settings())
    drawn = [ax for ax in fig.axes if ax.get_title(loc="left")]
    assert len(drawn) == 3
    for ax, expected in zip(drawn, values, strict=True):
        (rays,) = [c for c in ax.collections if isinstance(c, LineCollection)]
        assert len(rays.get_segments()) == 15
        np.testing.assert_array_equal(rays.get_array(), expected)
        assert ax.get_xlim() == drawn[0].get_xlim() and ax.get_ylim() == drawn[0].get_ylim()


def test_example_scene_figure_needs_a_panel() -> None:
    with pytest.raises(ValueError, match="at least one panel"):
        example_scene_figure([], settings=default_nav_settings())


def test_the_stability_figure_draws_the_radius_with_the_gate() -> None:
    from study.xai.figures import stability_figure

    radius = [2.0, 3.25, None]
    figure = stability_figure(
        ["T1", "S01", "S02"], [1, 1, 0.5], [1, 0.5, 0], [0.2, 0.3, 0.1], radius=radius,
        radius_gate=2.0,
    )  # fmt: skip
    panel = figure.axes[2]
    heights = [p.get_height() for p in panel.patches]
    assert heights[:2] == [2.0, 3.25] and np.isnan(heights[2])
    assert [line.get_ydata()[0] for line in panel.get_lines()] == [2.0]
    assert [t.get_text() for t in panel.get_xticklabels()] == ["T1", "S01", "S02"]
    assert len(stability_figure(["T1"], [1], [1], [0.2]).axes) == 2  # without radius, as before
