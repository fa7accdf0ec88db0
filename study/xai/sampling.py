"""Attributions over many states: the policy driving in seeded random worlds.

The distribution figure (paper Fig. 5) needs ``g``, ``g*`` over many states:
the paper's is over every state shown in the study. Before recorded data
exists they come from drives through the study's scenarios, or through
random worlds that look like them (:func:`study_like_scene`: five obstacles,
the robot at rest facing the goal), one drive of the protocol's length each
(3 s at 10 Hz = 30 steps), ended early by a collision or the goal.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from study.nav.geometry import Obstacle, Pose, Scene
from study.nav.settings import NavSettings
from study.nav.world import World
from study.nav.worlds import WorldDistribution, random_scene
from study.xai.errors import AttributionError
from study.xai.rollout import rollout

if TYPE_CHECKING:  # torch is imported only where a policy runs, not by the analysis
    from study.xai.live import Explainer

STUDY_LIKE_WORLDS = WorldDistribution(facing_goal_fraction=1.0)
"""Random worlds whose robot starts facing the goal, as in the study's scenarios."""


@dataclass(frozen=True)
class AttributionSample:
    """Per-step attributions of many drives; row i is one policy step.

    ``g`` is the raw gradient of ``v`` (m/s per state unit, lidar 0-14 and
    goal 15-16), ``g_star`` Eq. 2 of the lidar part, ``importance`` the
    objects' (argmin mode), ``episode`` and ``step`` locate the row.
    """

    states: NDArray[np.float32]
    g: NDArray[np.float32]
    g_star: NDArray[np.float32]
    degenerate: NDArray[np.bool_]
    importance: NDArray[np.float32]
    episode: NDArray[np.int64]
    step: NDArray[np.int64]

    @property
    def g_lidar(self) -> NDArray[np.float32]:
        return self.g[:, :-2]

    @property
    def g_goal(self) -> NDArray[np.float32]:
        return self.g[:, -2:]

    def __len__(self) -> int:
        return len(self.states)


def study_like_scene(seed: int, episode: int, *, n_obstacles: int = 5) -> Scene:
    """The random world of ``episode`` under ``seed``, in the robot's frame (start at 0, yaw 0)."""
    scene = random_scene(
        np.random.default_rng([seed, episode]),
        STUDY_LIKE_WORLDS,
        n_obstacles=n_obstacles,
        scene_id=f"random-{seed}-{episode}",
    )
    return in_robot_frame(scene)


def in_robot_frame(scene: Scene) -> Scene:
    """The same scene moved and turned so the robot starts at the origin facing +x (right)."""
    x0, y0, yaw0 = scene.start.x, scene.start.y, scene.start.yaw
    c, s = math.cos(yaw0), math.sin(yaw0)

    def to_robot(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - x0, y - y0
        return c * dx + s * dy, -s * dx + c * dy

    def turned(obstacle: Obstacle) -> Obstacle:
        x, y = to_robot(obstacle.x, obstacle.y)
        return replace(obstacle, x=x, y=y, yaw=math.remainder(obstacle.yaw - yaw0, 2 * math.pi))

    return Scene(
        start=Pose(0.0, 0.0, 0.0),
        goal=to_robot(*scene.goal),
        obstacles=tuple(turned(o) for o in scene.obstacles),
        id=scene.id,
    )


def drive(
    explainer: Explainer, scene: Scene, steps: int, settings: NavSettings | None = None
) -> tuple[list[Pose], AttributionSample]:
    """Drive ``scene`` with the policy for up to ``steps`` steps, explaining every state.

    Stops after a step that collides or reaches the goal. Returns the poses
    (start included) and one sample row per explained state.
    """
    world = World(scene, settings or explainer.settings)
    poses = [scene.start]
    rows: list[tuple[NDArray[np.float32], ...]] = []
    for step in rollout(explainer, world, steps, explain=True):
        e = step.explanation
        assert e is not None
        rows.append((step.state, e.g, e.g_star, np.asarray(e.degenerate), e.importance))
        poses.append(step.next_pose)
        if world.collides(step.next_pose) or world.reached_goal(step.next_pose):
            break
    states, g, g_star, degenerate, importance = (
        np.stack(column) for column in zip(*rows, strict=True)
    )
    return poses, AttributionSample(
        states=states,
        g=g,
        g_star=g_star,
        degenerate=degenerate.astype(bool),
        importance=importance,
        episode=np.zeros(len(rows), dtype=np.int64),
        step=np.arange(len(rows), dtype=np.int64),
    )


def rollout_attributions(
    explainer: Explainer,
    scenes: Sequence[Scene],
    *,
    steps: int,
    progress: Callable[[Iterable[Scene]], Iterable[Scene]] = iter,
) -> AttributionSample:
    """Attributions of one drive of up to ``steps`` steps through each scene.

    Row ``episode`` is the scene's position in ``scenes``; every scene needs
    the same number of obstacles (the importance columns). ``progress`` wraps
    the loop over scenes (e.g. ``tqdm``).
    """
    counts = {len(scene.obstacles) for scene in scenes}
    if len(counts) != 1:
        raise AttributionError(
            f"every scene needs the same number of obstacles to stack importance, got {counts}"
        )
    samples = []
    for episode, scene in enumerate(progress(scenes)):
        _, sample = drive(explainer, scene, steps, explainer.settings)
        samples.append(replace(sample, episode=np.full(len(sample), episode, dtype=np.int64)))
    return AttributionSample(
        **{
            name: np.concatenate([getattr(s, name) for s in samples])
            for name in AttributionSample.__dataclass_fields__
        }
    )
