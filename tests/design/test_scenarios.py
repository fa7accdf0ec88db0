"""Scenario generation: every validity and quality promise, rechecked independently.

A small set (8 study + 2 training scenarios) from a seeded random actor keeps
this fast; the shipped set is checked the same way in test_shipped.py. The
small set gates at 1 cm / 1 deg (grid and radius), the gate before the shipped
2 cm / 2 deg: at 2 cm a random actor keeps about 1 candidate in 190 and the set
takes some 8 minutes under load, at 1 cm as long as it did before; the
mechanism is the same, and test_shipped.py checks the 2 cm gate on the shipped set.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.stats import kendalltau, rankdata

from study.design.errors import GenerationError
from study.design.scenario_file import ScenarioSet
from study.design.scenarios import GenerationSettings, generate_scenarios
from study.nav.catalog import default_catalog
from study.nav.geometry import ObstacleArrays, Pose, cast_rays, clearance
from study.nav.world import World
from study.policy.network import ActorNetwork, random_actor, state_dict_hash
from study.protocol import default_nav_settings, load_protocol
from study.xai import object_importance, postprocess, vanilla_gradient

PROTOCOL = load_protocol()
SETTINGS = GenerationSettings(
    stability_position_m=0.01, stability_yaw_deg=1.0, min_stability_radius=1.0
)


def small_set(seed: int = 3, actor_seed: int = 0, **overrides: object) -> ScenarioSet:
    actor = random_actor(actor_seed)
    return generate_scenarios(
        actor,
        seed=seed,
        protocol=PROTOCOL,
        policy_hash=state_dict_hash(actor.mu.state_dict()),
        settings=replace(SETTINGS, **overrides),  # type: ignore[arg-type]
        study_count=8,
    )


@pytest.fixture(scope="module")
def generated() -> ScenarioSet:
    return small_set()


@pytest.fixture(scope="module")
def actor() -> ActorNetwork:
    return random_actor(0)


def all_scenarios(s: ScenarioSet) -> tuple:
    return (*s.training, *s.study)


@pytest.mark.slow
def test_counts_ids_and_sets(generated: ScenarioSet) -> None:
    assert [s.id for s in generated.study] == [f"S{i:02d}" for i in range(1, 9)]
    assert [s.id for s in generated.training] == ["T1", "T2"]
    assert [len(ids) for ids in generated.sets] == [2, 2, 2, 2]
    assert all(s.set_index is None for s in generated.training)


@pytest.mark.slow
def test_each_scenario_has_five_catalog_obstacles_o1_to_o5(generated: ScenarioSet) -> None:
    catalog = default_catalog()
    for s in all_scenarios(generated):
        assert s.scene.obstacle_ids == ("o1", "o2", "o3", "o4", "o5")
        for o in s.scene.obstacles:
            furniture = catalog.get(o.semantic_class)
            assert o.shape == furniture.shape
            assert o.height == pytest.approx(o.length / furniture.length * furniture.height)


@pytest.mark.slow
def test_layouts_do_not_overlap_and_start_goal_are_clear(generated: ScenarioSet) -> None:
    radius = default_nav_settings().robot.radius_m
    for s in all_scenarios(generated):
        obstacles = s.scene.obstacles
        for i, a in enumerate(obstacles):
            for b in obstacles[i + 1 :]:
                gap = math.hypot(a.x - b.x, a.y - b.y) - a.bounding_radius - b.bounding_radius
                assert gap >= SETTINGS.obstacle_gap - 1e-9
        start, goal = s.scene.start, s.scene.goal
        assert clearance(s.scene.arrays, start.x, start.y) >= radius + SETTINGS.start_margin
        assert clearance(s.scene.arrays, *goal) >= radius + SETTINGS.goal_margin


@pytest.mark.slow
def test_robot_starts_facing_a_goal_out_of_reach(generated: ScenarioSet) -> None:
    for s in all_scenarios(generated):
        start, goal = s.scene.start, s.scene.goal
        assert start.yaw == pytest.approx(math.atan2(goal[1] - start.y, goal[0] - start.x))
        assert SETTINGS.min_goal_distance <= math.dist((start.x, start.y), goal)
        assert math.dist((start.x, start.y), goal) <= SETTINGS.max_goal_distance


@pytest.mark.slow
def test_every_drive_stays_in_the_corridor_the_participant_app_keeps_free(
    generated: ScenarioSet,
) -> None:
    """Rechecked point to segment, by projection onto the start-goal line."""
    assert SETTINGS.max_drive_deviation_m == 1.0
    for s in all_scenarios(generated):
        start = np.array([s.scene.start.x, s.scene.start.y])
        goal = np.array(s.scene.goal)
        for p in s.expected.path:
            point = np.array([p.x, p.y])
            t = min(
                max(float(np.dot(point - start, goal - start) / np.sum((goal - start) ** 2)), 0), 1
            )
            assert np.linalg.norm(point - start - t * (goal - start)) <= 1.0 + 1e-9, s.id


def test_torch_replay_of_the_drive_never_collides_and_matches_the_path(
    generated: ScenarioSet, actor: ActorNetwork
) -> None:
    steps = PROTOCOL.timing.drive_steps
    for s in all_scenarios(generated):
        world = World(s.scene, default_nav_settings())
        pose = s.scene.start
        path = [pose]
        for _ in range(steps):
            with torch.no_grad():
                action = actor(torch.as_tensor(world.state(pose))).numpy()
            pose = world.move(pose, action)
            path.append(pose)
            assert not world.collides(pose), s.id
        assert len(s.expected.path) == steps + 1
        assert s.expected.halt_step == steps - 1
        moved = math.dist((path[-1].x, path[-1].y), (path[0].x, path[0].y))
        assert moved >= SETTINGS.min_drive_distance
        np.testing.assert_allclose(
            [(p.x, p.y, p.yaw) for p in path],
            [(p.x, p.y, p.yaw) for p in s.expected.path],
            atol=1e-4,
        )


@pytest.mark.slow
def test_expected_importance_matches_torch_autograd_at_the_halt_state(
    generated: ScenarioSet, actor: ActorNetwork
) -> None:
    """Reference: study.xai.vanilla_gradient (torch autograd), not the generator's numpy path."""
    for s in all_scenarios(generated):
        world = World(s.scene, default_nav_settings())
        halt = s.expected.halt_pose
        scan = world.scan(halt)
        g = vanilla_gradient(actor, world.state(halt, scan))
        g_star, _ = postprocess(g[:15])
        importance = object_importance(g_star, scan.distances, scan.hit_index, 5)
        np.testing.assert_allclose(s.expected.importance, importance, atol=1e-5)


@pytest.mark.slow
def test_rankings_are_not_degenerate_and_gaps_reported(generated: ScenarioSet) -> None:
    for s in all_scenarios(generated):
        values = np.array(s.expected.importance)
        ordered = np.sort(values)[::-1]
        gaps = -np.diff(ordered)
        assert np.count_nonzero(values == 0) <= 1
        assert gaps.min() >= SETTINGS.min_importance_gap
        assert s.expected.min_gap == pytest.approx(gaps.min())
        assert s.expected.ties == 0
        ids = s.scene.obstacle_ids
        assert [values[ids.index(i)] for i in s.expected.ranking] == list(ordered)
        assert sorted(s.expected.ranks) == [1.0, 2.0, 3.0, 4.0, 5.0]


def torch_ranks_at(world: World, actor: ActorNetwork, pose: Pose) -> tuple[float, ...]:
    """Average ranks of the importance at ``pose``, by torch autograd (not the generator's path)."""
    scan = world.scan(pose)
    g_star, _ = postprocess(vanilla_gradient(actor, world.state(pose, scan))[:15])
    importance = object_importance(g_star, scan.distances, scan.hit_index, 5)
    return tuple(rankdata(-importance.astype(np.float64), method="average"))


def moved(pose: Pose, forward: float, left: float, turn: float) -> Pose:
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return Pose(pose.x + c * forward - s * left, pose.y + s * forward + c * left, pose.yaw + turn)


@pytest.mark.slow
def test_every_kept_ground_truth_survives_every_move_of_the_halt_grid(
    generated: ScenarioSet, actor: ActorNetwork
) -> None:
    step, turn = SETTINGS.stability_position_m, math.radians(SETTINGS.stability_yaw_deg)
    grid = [
        (a, b, c) for a, b, c in itertools.product((-1, 0, 1), repeat=3) if (a, b, c) != (0, 0, 0)
    ]
    assert SETTINGS.min_halt_stability == 1.0 and len(grid) == 26
    for s in all_scenarios(generated):
        world = World(s.scene, default_nav_settings())
        for a, b, c in grid:
            pose = moved(s.expected.halt_pose, a * step, b * step, c * turn)
            assert torch_ranks_at(world, actor, pose) == s.expected.ranks, (s.id, a, b, c)
        assert s.stability is not None
        assert s.stability.halt.perturbations == 26 and s.stability.halt.ranking_kept == 1.0
        assert s.stability.halt.mean_tau == pytest.approx(1.0)
        assert s.stability.start.perturbations == 6
    assert generated.settings["rejections"]["unstable halt"] > 0


def grid_moves(scale: float) -> list[tuple[float, float, float]]:
    """The 26 halt moves of scale ``scale`` (``scale`` cm and ``scale`` deg), as offsets."""
    return [
        (a * scale / 100, b * scale / 100, c * math.radians(scale))
        for a, b, c in itertools.product((-1, 0, 1), repeat=3)
        if (a, b, c) != (0, 0, 0)
    ]


@pytest.mark.slow
def test_the_radius_is_the_largest_scale_up_to_which_every_halt_grid_keeps_the_ranking(
    generated: ScenarioSet, actor: ActorNetwork
) -> None:
    """Rechecked with torch autograd at every 0.25 cm / 0.25 deg scale up to one past the radius."""
    assert SETTINGS.min_stability_radius == 1.0
    for s in all_scenarios(generated)[:4]:
        assert s.stability is not None and s.stability.radius is not None
        radius = s.stability.radius
        assert SETTINGS.min_stability_radius <= radius <= 5.0 and (radius * 4).is_integer()
        world = World(s.scene, default_nav_settings())
        halt = s.expected.halt_pose
        for k in range(1, int(radius * 4) + 1):
            for offset in grid_moves(k / 4):
                assert torch_ranks_at(world, actor, moved(halt, *offset)) == s.expected.ranks
        if radius < 5.0:
            beyond = [
                torch_ranks_at(world, actor, moved(halt, *o)) for o in grid_moves(radius + 0.25)
            ]
            assert any(ranks != s.expected.ranks for ranks in beyond), s.id


@pytest.mark.slow
def test_the_nearness_baseline_is_stored_and_its_running_means_stay_in_bounds(
    generated: ScenarioSet,
) -> None:
    """Distances rechecked by clearance; with each kept scenario the means stay in the bounds."""
    path_sum = halt_sum = 0.0
    kept = [*generated.study, *generated.training]  # the order they were kept in
    for n, s in enumerate(kept, start=1):
        baseline = s.baseline
        assert baseline is not None
        halt = s.expected.halt_pose
        for o, near_path, near_halt in zip(
            s.scene.obstacles, baseline.path_distance, baseline.halt_distance, strict=True
        ):
            single = ObstacleArrays.from_obstacles((o,))
            assert near_halt == pytest.approx(clearance(single, halt.x, halt.y))
            assert near_path == pytest.approx(
                min(clearance(single, p.x, p.y) for p in s.expected.path)
            )
        importance = np.asarray(s.expected.importance)
        for distance, tau in ((baseline.path_distance, baseline.path_tau),
                              (baseline.halt_distance, baseline.halt_tau)):  # fmt: skip
            assert tau == pytest.approx(kendalltau(importance, -np.asarray(distance)).statistic)
        assert s.difficulty.nearest_first_tau == baseline.halt_tau
        path_sum, halt_sum = path_sum + baseline.path_tau, halt_sum + baseline.halt_tau
        assert path_sum / n <= SETTINGS.max_mean_path_tau + 1e-9
        assert halt_sum / n <= SETTINGS.max_mean_halt_tau + 1e-9


@pytest.mark.slow
def test_the_start_figure_is_the_share_of_redrives_keeping_the_ranking(
    generated: ScenarioSet, actor: ActorNetwork
) -> None:
    step, turn = SETTINGS.stability_position_m, math.radians(SETTINGS.stability_yaw_deg)
    moves = [(sign * step, 0, 0) for sign in (-1, 1)] + [(0, sign * step, 0) for sign in (-1, 1)]
    moves += [(0, 0, sign * turn) for sign in (-1, 1)]
    for s in all_scenarios(generated)[:4]:
        world = World(s.scene, default_nav_settings())
        kept = 0
        for offset in moves:
            pose = moved(s.scene.start, *offset)
            for _ in range(s.expected.halt_step):
                with torch.no_grad():
                    action = actor(torch.as_tensor(world.state(pose))).numpy()
                pose = world.move(pose, action)
            kept += torch_ranks_at(world, actor, pose) == s.expected.ranks
        assert s.stability is not None
        assert s.stability.start.ranking_kept == pytest.approx(kept / 6), s.id


@pytest.mark.slow
def test_the_gate_off_keeps_unstable_ground_truths_and_records_them() -> None:
    ungated = small_set(
        min_halt_stability=0.0, min_stability_radius=0.0, max_mean_path_tau=1, max_mean_halt_tau=1
    )
    rejections = ungated.settings["rejections"]
    assert not {"unstable halt", "halt radius", "nearness heuristic"} & set(rejections)
    kept = [s.stability.halt.ranking_kept for s in all_scenarios(ungated) if s.stability]
    assert len(kept) == 10 and min(kept) < 1.0
    radii = [s.stability.radius for s in all_scenarios(ungated) if s.stability]
    assert min(r for r in radii if r is not None) < 2.0


@pytest.mark.slow
def test_observer_stands_clear_and_sees_every_object(generated: ScenarioSet) -> None:
    half = math.radians(SETTINGS.fov_deg / 2)
    for s in all_scenarios(generated):
        o = s.observer
        assert clearance(s.scene.arrays, o.x, o.y) >= SETTINGS.observer_clearance
        for p in (*s.expected.path, Pose(*s.scene.goal, 0.0)):
            assert math.dist((o.x, o.y), (p.x, p.y)) >= SETTINGS.observer_path_clearance
        for obstacle in s.scene.obstacles:
            corners = (
                obstacle.corners()
                if obstacle.shape == "box"
                else np.array([[obstacle.x, obstacle.y]])
            )
            for x, y in corners:
                bearing = math.remainder(math.atan2(y - o.y, x - o.x) - o.yaw, 2 * math.pi)
                assert abs(bearing) <= half
        angles = np.radians(np.arange(-45.0, 45.0, 0.25))
        rays = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        hits = cast_rays(s.scene.arrays, o, rays, 50.0)[1]
        assert set(hits[hits >= 0].tolist()) == {0, 1, 2, 3, 4}, s.id


@pytest.mark.slow
def test_generation_is_deterministic_and_seeded(generated: ScenarioSet) -> None:
    again = small_set()
    assert again == generated
    assert again.settings == generated.settings and again.balance == generated.balance
    other = small_set(seed=4)
    assert other.study[0].scene != generated.study[0].scene


@pytest.mark.slow
def test_settings_policy_and_rejections_are_recorded(generated: ScenarioSet, actor) -> None:
    assert generated.policy_hash == state_dict_hash(actor.mu.state_dict())
    assert generated.protocol_hash == PROTOCOL.content_hash
    assert generated.settings["min_importance_gap"] == SETTINGS.min_importance_gap
    rejected = sum(generated.settings["rejections"].values())
    assert generated.settings["attempts"] == rejected + 10


@pytest.mark.slow
def test_scenarios_are_unique(generated: ScenarioSet) -> None:
    layouts = {tuple((o.x, o.y) for o in s.scene.obstacles) for s in all_scenarios(generated)}
    assert len(layouts) == 10


def test_gives_up_after_bounded_attempts_naming_the_failed_checks() -> None:
    with pytest.raises(GenerationError, match=r"kept \d+ of 10 scenarios after 5 attempts") as info:
        small_set(max_attempts=5, min_importance_gap=0.2)
    assert "importance gap" in str(info.value) or "several objects at zero" in str(info.value)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"min_importance_gap": 0.3}, "cannot separate 5 importances"),
        ({"min_goal_distance": 1.5}, "could reach the goal"),
        ({"fov_deg": 8.0}, "fov_deg"),
        ({"max_attempts": 0}, "max_attempts"),
        ({"min_halt_stability": 1.5}, "min_halt_stability is a share"),
        ({"min_start_stability": -0.1}, "min_start_stability is a share"),
        ({"stability_position_m": -0.01}, "perturbation steps must be >= 0"),
        ({"min_stability_radius": 5.5}, "min_stability_radius 5.5"),
        ({"max_drive_deviation_m": 0.0}, "max_drive_deviation_m must be > 0"),
        ({"max_mean_halt_tau": 1.5}, "max_mean_halt_tau is a mean Kendall tau"),
    ],
)
def test_impossible_settings_are_refused_up_front(override: dict, message: str) -> None:
    with pytest.raises(GenerationError, match=message):
        small_set(**override)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seeds_are_refused(seed: object) -> None:
    with pytest.raises(GenerationError, match="seed must be a whole number"):
        small_set(seed=seed)  # type: ignore[arg-type]


def test_study_count_must_split_into_equal_sets(actor: ActorNetwork) -> None:
    with pytest.raises(GenerationError, match="cannot be split into 4 equal sets"):
        generate_scenarios(actor, seed=1, protocol=PROTOCOL, policy_hash="x", study_count=6)
