"""Ground-truth stability: the pure comparison, and a hand-built actor whose ranking flips."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from study.nav import World
from study.nav.geometry import Obstacle, Pose, Scene
from study.policy.network import ActorNetwork
from study.protocol import default_nav_settings
from study.xai import AttributionError, Explainer, ground_truth
from study.xai.stability import (
    PerturbationGrid,
    compare_rankings,
    halt_stability,
    importance_at,
    offset_pose,
    same_ranking_share,
    start_stability,
)

# --- the pure comparison -------------------------------------------------------------------


def test_compare_rankings_counts_full_ranking_top_object_and_tau() -> None:
    reference = [0.9, 0.5, 0.2, 0.0]
    perturbed = [
        [0.8, 0.6, 0.1, 0.0],  # same ranking
        [0.8, 0.1, 0.6, 0.0],  # 2 and 3 swap: top kept, tau 2/3
        [0.1, 0.8, 0.5, 0.0],  # top changes: tau 1/3
        [0.3, 0.3, 0.3, 0.3],  # constant: nothing kept, tau counted as 0
    ]
    result = compare_rankings(reference, perturbed)
    assert result.perturbations == 4
    assert result.ranking_kept == 0.25
    assert result.top_kept == 0.5
    assert result.mean_tau == pytest.approx((1 + 2 / 3 + 1 / 3 + 0) / 4)
    assert result.min_tau == 0.0


def test_a_new_tie_changes_the_ranking_and_a_shared_top_must_stay_shared() -> None:
    reference = [1.0, 1.0, 0.5]
    assert compare_rankings(reference, [[0.9, 0.9, 0.1]]).ranking_kept == 1.0
    split = compare_rankings(reference, [[1.0, 0.9, 0.5]])
    assert split.ranking_kept == 0.0 and split.top_kept == 0.0
    tie = compare_rankings([1.0, 0.5, 0.0], [[1.0, 0.5, 0.5]])
    assert tie.ranking_kept == 0.0 and tie.top_kept == 1.0


def test_compare_rankings_refuses_mismatched_shapes() -> None:
    with pytest.raises(AttributionError, match=r"perturbed \(P, n\)"):
        compare_rankings([1.0, 0.5], [[1.0, 0.5, 0.2]])
    with pytest.raises(AttributionError, match="P >= 1"):
        compare_rankings([1.0, 0.5], np.zeros((0, 2)))


def test_same_ranking_share_counts_consecutive_steps() -> None:
    drive = [[0.9, 0.1], [0.8, 0.2], [0.1, 0.9], [0.2, 0.8], [0.3, 0.7]]
    assert same_ranking_share(drive) == 0.75
    assert math.isnan(same_ranking_share([[0.9, 0.1]]))


def test_grid_offsets_and_poses_in_the_robot_frame() -> None:
    grid = PerturbationGrid(position_m=0.02, yaw_deg=2.0)
    halt = grid.halt_offsets()
    assert len(halt) == 26 == len(set(halt)) and (0.0, 0.0, 0.0) not in halt
    assert {abs(o[0]) for o in halt} == {0.0, 0.02}
    assert {abs(o[2]) for o in halt} == {0.0, math.radians(2.0)}
    assert len(grid.start_offsets()) == 6
    assert all(np.count_nonzero(o) == 1 for o in grid.start_offsets())
    moved = offset_pose(Pose(1.0, 2.0, math.pi / 2), (0.1, 0.2, 0.5))
    assert (moved.x, moved.y, moved.yaw) == pytest.approx((0.8, 2.1, math.pi / 2 + 0.5))
    with pytest.raises(AttributionError, match="not both 0"):
        PerturbationGrid(0.0, 0.0)


# --- a hand-built actor whose ranking flips 1 cm ahead -------------------------------------

FACE_M = 2.0
"""The wall o1 ahead: its face is 2.0 m in front of the robot, sensed in sector 0."""
THRESHOLD_M = FACE_M - 0.005
"""The actor's ReLU kink: sector 0's reading at 1.995 m (5 mm closer than the halt pose)."""


def kinked_actor(range_m: float = 6.0) -> ActorNetwork:
    """z_v = 3 relu(s0 - c) + 0.5 relu(c - s0) + relu(s3): |g0| is 3 beyond the kink, 0.5 before.

    The lidar gradient is (|g0|, 0, 0, 1, 0, ...), so Eq. 2 gives sector 0 (o1 ahead)
    g* = 1 and sector 3 (o2, 72 deg left) 1/3 beyond the kink, and 0.5 and 1 before it.
    """
    actor = ActorNetwork(17, 2, (3,)).eval()
    c = THRESHOLD_M / range_m
    first, last = actor.mu[0], actor.mu[2]
    with torch.no_grad():
        for layer in (first, last):
            layer.weight.zero_()
            layer.bias.zero_()
        first.weight[0, 0], first.bias[0] = 1.0, -c
        first.weight[1, 0], first.bias[1] = -1.0, c
        first.weight[2, 3] = 1.0
        last.weight[0] = torch.tensor([3.0, 0.5, 1.0])
    return actor


def kinked_scene() -> Scene:
    wall = Obstacle("o1", "wall", "box", FACE_M + 0.25, 0.0, 0.0, 0.5, 3.0, 1.0)
    bearing = math.radians(72)
    plant = Obstacle(
        "o2",
        "plant",
        "circle",
        1.5 * math.cos(bearing),
        1.5 * math.sin(bearing),
        0.0,
        0.4,
        0.4,
        1.0,
    )
    return Scene(start=Pose(0.0, 0.0, 0.0), goal=(4.0, -3.0), obstacles=(wall, plant), id="kink")


def test_the_hand_built_ranking_flips_exactly_where_the_robot_moves_1_cm_ahead() -> None:
    explainer, scene = Explainer(kinked_actor()), kinked_scene()
    world = World(scene, default_nav_settings())
    halt = scene.start
    reference = importance_at(explainer, world, [halt])[0]
    assert ground_truth(reference, scene.obstacle_ids).ranking == ("o1", "o2")
    np.testing.assert_allclose(reference, [1.0, 1 / 3], rtol=1e-6)
    # 9 of the 26 grid poses are 1 cm ahead (sector 0 reads 1.990 m < 1.995 m): o2 > o1.
    ahead = [o for o in PerturbationGrid().halt_offsets() if o[0] > 0]
    moved = importance_at(explainer, world, [offset_pose(halt, o) for o in ahead])
    np.testing.assert_allclose(moved, np.tile([0.5, 1.0], (9, 1)), rtol=1e-6)
    result = halt_stability(explainer, world, halt, reference)
    assert result.perturbations == 26
    assert result.ranking_kept == result.top_kept == pytest.approx(17 / 26)
    assert result.mean_tau == pytest.approx((17 - 9) / 26)  # two objects: tau is +1 or -1
    assert result.min_tau == -1.0
    # A grid of 4 mm stays on the far side of the kink (5 mm away): nothing flips.
    assert (
        halt_stability(explainer, world, halt, reference, PerturbationGrid(0.004)).ranking_kept == 1
    )


@pytest.mark.parametrize("back_cm", [0.0, 1.0, 3.0])
def test_the_radius_is_the_last_scale_short_of_the_kink(back_cm: float) -> None:
    """The kink lies 0.5 cm ahead of the start; from ``back_cm`` behind it, the grid of
    scale s (s cm ahead) keeps the ranking while s stays below back_cm + 0.5."""
    from study.xai.stability import stability_radius

    explainer, scene = Explainer(kinked_actor()), kinked_scene()
    world = World(scene, default_nav_settings())
    halt = Pose(-back_cm / 100, 0.0, 0.0)
    reference = importance_at(explainer, world, [halt])[0]
    radius = stability_radius(explainer, world, halt, reference)
    assert radius == back_cm + 0.25
    for scale, kept in ((radius, True), (radius + 0.25, False)):
        grid = PerturbationGrid(scale / 100, scale)
        assert (halt_stability(explainer, world, halt, reference, grid).ranking_kept == 1) is kept
    assert stability_radius(explainer, world, halt, reference, up_to=0.25) == 0.25
    far = Pose(-0.2, 0.0, 0.0)  # 20.5 cm short of the kink: capped at 5 cm / 5 deg
    far_reference = importance_at(explainer, world, [far])[0]
    assert stability_radius(explainer, world, far, far_reference) == 5.0


def test_start_stability_redrives_from_each_moved_start() -> None:
    explainer, scene = Explainer(kinked_actor()), kinked_scene()
    world = World(scene, default_nav_settings())
    reference = importance_at(explainer, world, [scene.start])[0]
    # halt_step 0: the halt state is the start itself, so only the start 1 cm ahead flips.
    assert start_stability(explainer, world, 0, reference).ranking_kept == pytest.approx(5 / 6)
    # One step of the drive (about 3 cm ahead) carries every start past the kink.
    assert start_stability(explainer, world, 1, reference).ranking_kept == 0.0


def test_ranking_agreement_between_two_methods() -> None:
    from study.xai.stability import ranking_agreement

    a = [("o1", "o2", "o3"), ("o2", "o1", "o3")]
    b = [("o1", "o2", "o3"), ("o2", "o3", "o1")]
    result = ranking_agreement(a, b)
    assert result["same_ranking"] == 0.5 and result["same_top"] == 1.0
    assert result["mean_tau"] == pytest.approx((1 + 1 / 3) / 2)  # one discordant pair of three
    with pytest.raises(AttributionError, match="aligned"):
        ranking_agreement(a, b[:1])
