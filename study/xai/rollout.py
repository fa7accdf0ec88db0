"""The policy's drive through a world, one step at a time: the one rollout loop.

:func:`rollout` yields a :class:`PolicyStep` per policy step from a start pose;
the caller keeps what it needs (poses, states, explanations) and ends the drive
where its rule says (a collision, the goal, a fixed number of steps). The
scenario generator, the attribution sampler, the stability check and the
simulation's calibration all drive the policy through it.

>>> from study.nav import World, random_scene
>>> from study.policy.network import random_actor
>>> from study.xai.live import Explainer
>>> explainer = Explainer(random_actor(seed=0))
>>> world = World(random_scene(np.random.default_rng(1), n_obstacles=5), explainer.settings)
>>> steps = list(rollout(explainer, world, 3, explain=True))
>>> [s.index for s in steps], steps[1].pose == steps[0].next_pose
([0, 1, 2], True)
>>> steps[0].explanation.importance.shape
(5,)
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from study.nav.geometry import Pose
from study.nav.world import Scan, World

if TYPE_CHECKING:  # the live path loads torch; a rollout only needs what it is handed
    from study.xai.live import Explainer, StepExplanation


@dataclass(frozen=True)
class PolicyStep:
    """One policy step: the state at ``pose``, the action taken and the pose it led to.

    ``scan`` and ``explanation`` are set when the drive explains every state
    (``explain=True``), else ``None``.
    """

    index: int
    pose: Pose
    state: NDArray[np.float32]
    action: NDArray[np.float32]
    next_pose: Pose
    scan: Scan | None = None
    explanation: StepExplanation | None = None


def rollout(
    explainer: Explainer,
    world: World,
    steps: int,
    *,
    start: Pose | None = None,
    explain: bool = False,
) -> Iterator[PolicyStep]:
    """Drive the policy from ``start`` (the scene's start by default) for up to ``steps`` steps.

    With ``explain`` each state is explained (action, gradient, ``g*``, object
    importance, at the cost of the gradient); without, only the action is
    computed. The generator never stops early: the caller breaks out where
    its drive ends.
    """
    pose = world.scene.start if start is None else start
    n_objects = len(world.scene.obstacles)
    for index in range(steps):
        scan: Scan | None = None
        explanation: StepExplanation | None = None
        if explain:
            scan = world.scan(pose)
            state = world.state(pose, scan)
            explanation = explainer.explain(state, scan.distances, scan.hit_index, n_objects)
            action = explanation.action
        else:
            state = world.state(pose)
            action = explainer.act(state)
        next_pose = world.move(pose, action)
        yield PolicyStep(index, pose, state, action, next_pose, scan, explanation)
        pose = next_pose
