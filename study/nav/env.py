"""The Gymnasium environment of the navigation policy."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from study.nav.geometry import Pose, Scene
from study.nav.kinematics import to_velocity, unicycle_step
from study.nav.reward import jerk_max, normalised_jerk, reward_terms
from study.nav.settings import NavSettings
from study.nav.world import Scan, World
from study.nav.worlds import WorldDistribution, random_scene

ENV_ID = "xvr/Nav-v0"


class NavEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """A disc robot with a 2-D lidar drives to a goal among furniture.

    ## Description
    Each episode draws a random world (see :mod:`study.nav.worlds`) from
    ``self.np_random``, or uses a fixed :class:`~study.nav.geometry.Scene`
    passed as ``scene=`` or ``reset(options={"scene": ...})``.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: ``a0`` maps to the linear velocity
    ``v = (a0 + 1) / 2 * 0.5`` m/s, ``a1`` to the angular velocity
    ``omega = a1 * 1.0`` rad/s (limits from ``settings.action``).

    ## Observation Space
    ``Box((17,), float32)``:

    =====  ============================================  =========  =========
    index  observation                                    min        max
    =====  ============================================  =========  =========
    0-14   min-pooled lidar sector k / 6 m (0 = ahead)    0          1
    15     goal distance, min(d, 10) / 10                 0          1
    16     goal bearing relative to heading / pi          -1         1
    =====  ============================================  =========  =========

    ## Rewards
    +20 on reaching the goal (d < 0.3 m), -20 on collision, -1 on timeout,
    and every step a jerk penalty (-1e-7 times the normalised jerk), a time
    penalty of -0.001 and -0.001 while the nearest lidar return is under 0.4 m.
    ``info`` holds each term as ``reward_<term>`` (see :mod:`study.nav.reward`).

    ## Episode End
    Terminated on reaching the goal or on collision (the nearest obstacle
    closer than the robot radius; collision wins if both happen in one step).
    Truncated after ``max_episode_steps`` steps (default 300, 30 s).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (Gymnasium API)

    def __init__(
        self,
        *,
        settings: NavSettings,
        distribution: WorldDistribution | None = None,
        scene: Scene | None = None,
        max_episode_steps: int = 300,
        render_mode: str | None = None,
    ) -> None:
        self.settings = settings
        self.distribution = distribution or WorldDistribution()
        self.fixed_scene = scene
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        sectors = self.settings.lidar.sectors
        low = np.zeros(sectors + 2, dtype=np.float32)
        low[-1] = -1.0
        self.observation_space = spaces.Box(low, np.ones(sectors + 2, np.float32), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._j_max = jerk_max(self.settings.action, self.settings.policy_hz)
        self.world: World | None = None
        self.pose = Pose(0.0, 0.0, 0.0)
        self.scan: Scan | None = None
        self.steps = 0
        self._previous_velocities: tuple[tuple[float, float], tuple[float, float]] = (
            (0.0, 0.0),
            (0.0, 0.0),
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        scene = (options or {}).get("scene") or self.fixed_scene
        if scene is None:
            scene = random_scene(self.np_random, self.distribution)
        self.world = World(scene, self.settings)
        self.pose = scene.start
        self.steps = 0
        self._previous_velocities = ((0.0, 0.0), (0.0, 0.0))  # at rest before the first step
        self.scan = self.world.scan(self.pose)
        return self.world.state(self.pose, self.scan), self._info()

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        world = self.world
        velocity = to_velocity(action, self.settings.action)
        v, omega = velocity
        self.pose = unicycle_step(self.pose, v, omega, self.settings.dt)
        self.steps += 1
        self.scan = world.scan(self.pose)
        collided = world.collides(self.pose, self.scan)
        reached = world.reached_goal(self.pose) and not collided
        timed_out = self.steps >= self.max_episode_steps and not (collided or reached)
        jerk = normalised_jerk(
            velocity,
            self._previous_velocities[0],
            self._previous_velocities[1],
            j_max=self._j_max,
            policy_hz=self.settings.policy_hz,
        )
        self._previous_velocities = (velocity, self._previous_velocities[0])
        terms = reward_terms(
            jerk=jerk,
            min_lidar_distance=float(self.scan.distances.min()),
            reached_goal=reached,
            collided=collided,
            timed_out=timed_out,
            settings=self.settings.reward,
        )
        info = self._info()
        info.update(terms.as_info())
        info.update(is_success=reached, collision=collided, timeout=timed_out, jerk=jerk)
        state = world.state(self.pose, self.scan)
        return state, terms.total, collided or reached, timed_out, info

    def _info(self) -> dict[str, Any]:
        return {"pose": self.pose, "steps": self.steps}

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array" or self.world is None:
            return None
        from study.nav.render import scene_to_rgb

        return scene_to_rgb(self.world.scene, self.pose, self.settings)


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="study.nav.env:NavEnv")
