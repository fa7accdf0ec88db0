"""Evaluation of an actor on seeded worlds: outcome counts with Wilson intervals.

World ``j`` of an evaluation is drawn by ``NavEnv.reset(seed=seed_start + j)``
from the evaluation's :class:`~study.nav.worlds.WorldDistribution`, so the
same seeds give the same worlds on every machine. The actor acts
deterministically (no exploration noise).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.stats import norm

from study.nav.env import NavEnv
from study.nav.settings import NavSettings
from study.nav.worlds import WorldDistribution
from study.policy.config import TrainingConfig
from study.protocol import default_nav_settings

Outcome = Literal["success", "collision", "timeout"]
OUTCOMES: tuple[Outcome, ...] = ("success", "collision", "timeout")

Act = Callable[[NDArray[np.float32]], NDArray[np.float32]]
"""A deterministic policy: one 17-value state to one network action in [-1, 1]^2."""


def wilson_interval(count: int, total: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of the proportion ``count / total``.

    Notes
    -----
    With ``p = count / total`` and ``z`` the two-sided normal quantile,

    ``(p + z^2 / 2n +- z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n)``.

    Unlike the normal (Wald) interval it stays inside [0, 1] and is not empty
    at 0 or ``total`` successes.

    >>> [round(x, 4) for x in wilson_interval(475, 500)]
    [0.9272, 0.9659]
    """
    if total < 1 or not 0 <= count <= total:
        raise ValueError(f"need 0 <= count <= total and total >= 1, got {count}/{total}")
    z = float(norm.ppf(0.5 + confidence / 2))
    p = count / total
    denominator = 1 + z**2 / total
    centre = (p + z**2 / (2 * total)) / denominator
    half = z * math.sqrt(p * (1 - p) / total + z**2 / (4 * total**2)) / denominator
    # at 0 or ``total`` the bound is exactly 0 or 1; rounding would leave 1e-17 beside it
    low = 0.0 if count == 0 else centre - half
    high = 1.0 if count == total else centre + half
    return low, high


@dataclass(frozen=True)
class EpisodeOutcome:
    """How one evaluation episode ended."""

    seed: int
    outcome: Outcome
    steps: int
    episode_return: float


@dataclass(frozen=True)
class EvaluationResult:
    """Outcomes of an evaluation; rates with Wilson intervals via :meth:`summary`."""

    episodes: tuple[EpisodeOutcome, ...]
    confidence: float = 0.95

    def count(self, outcome: Outcome) -> int:
        return sum(e.outcome == outcome for e in self.episodes)

    def rate(self, outcome: Outcome) -> float:
        return self.count(outcome) / len(self.episodes)

    def summary(self) -> dict[str, Any]:
        """Counts, rates and intervals per outcome, plus mean steps of successful episodes."""
        n = len(self.episodes)
        summary: dict[str, Any] = {"episodes": n, "confidence": self.confidence}
        for outcome in OUTCOMES:
            low, high = wilson_interval(self.count(outcome), n, self.confidence)
            summary[outcome] = {
                "count": self.count(outcome),
                "rate": self.rate(outcome),
                "ci_low": low,
                "ci_high": high,
            }
        successes = [e.steps for e in self.episodes if e.outcome == "success"]
        summary["mean_success_steps"] = float(np.mean(successes)) if successes else None
        summary["mean_return"] = float(np.mean([e.episode_return for e in self.episodes]))
        return summary


def run_episode(env: NavEnv, act: Act, seed: int) -> EpisodeOutcome:
    """Drive one episode on the world of ``seed`` until it terminates or truncates."""
    state, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        state, reward, terminated, truncated, info = env.step(act(state))
        total += reward
        if terminated or truncated:
            break
    outcome: Outcome = (
        "collision" if info["collision"] else "success" if info["is_success"] else "timeout"
    )
    return EpisodeOutcome(seed=seed, outcome=outcome, steps=info["steps"], episode_return=total)


def evaluate(
    act: Act,
    seeds: Sequence[int],
    distribution: WorldDistribution,
    *,
    max_episode_steps: int,
    settings: NavSettings | None = None,
    progress: Callable[[EpisodeOutcome], None] | None = None,
) -> EvaluationResult:
    """Run one episode per seed and collect the outcomes (``progress`` is told each one).

    ``settings`` default to the shipped study protocol's world, the one the policy is trained in.
    """
    env = NavEnv(
        settings=settings or default_nav_settings(),
        distribution=distribution,
        max_episode_steps=max_episode_steps,
    )
    episodes = []
    for seed in seeds:
        episode = run_episode(env, act, seed)
        episodes.append(episode)
        if progress is not None:
            progress(episode)
    return EvaluationResult(tuple(episodes))


def actor_policy(actor: Any) -> Act:
    """Wrap a torch actor (``ActorNetwork`` or SB3's ``mu``) as a deterministic :data:`Act`."""
    import torch

    def act(state: NDArray[np.float32]) -> NDArray[np.float32]:
        with torch.no_grad():
            action = actor(torch.as_tensor(state, dtype=torch.float32).unsqueeze(0))
        return action[0].numpy()

    return act


def held_out_evaluation(
    actor: Any,
    config: TrainingConfig,
    *,
    episodes: int | None = None,
    facing_goal: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """The held-out test of ``config``: outcome rates with Wilson intervals on its test worlds.

    ``facing_goal`` switches to the study-like worlds (``facing_goal_fraction = 1``).
    """
    worlds = config.evaluation.test_worlds
    if facing_goal:
        worlds = dataclasses.replace(worlds, facing_goal_fraction=1.0)
    seeds = config.evaluation.test_seeds(episodes)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(seeds), unit="world", desc="evaluate", dynamic_ncols=True)
    result = evaluate(
        actor_policy(actor),
        seeds,
        worlds,
        max_episode_steps=config.max_episode_steps,
        progress=(lambda _: bar.update()) if bar is not None else None,
    )
    if bar is not None:
        bar.close()
    summary = result.summary()
    summary["worlds"] = {
        "seed_start": seeds.start,
        "seed_stop": seeds.stop,
        "obstacles": worlds.min_obstacles
        if worlds.min_obstacles == worlds.max_obstacles
        else [worlds.min_obstacles, worlds.max_obstacles],
        "facing_goal_fraction": worlds.facing_goal_fraction,
        "distribution": dataclasses.asdict(worlds),
        "max_episode_steps": config.max_episode_steps,
    }
    summary["outcomes"] = [[e.seed, e.outcome, e.steps] for e in result.episodes]
    return summary
