"""Evaluation counts outcomes correctly and reports Wilson intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from statsmodels.stats.proportion import proportion_confint

from study.nav.env import NavEnv
from study.nav.worlds import WorldDistribution
from study.policy.evaluation import (
    EpisodeOutcome,
    EvaluationResult,
    evaluate,
    run_episode,
    wilson_interval,
)
from study.protocol import default_nav_settings

EMPTY_WORLDS = WorldDistribution(min_obstacles=0, max_obstacles=0, facing_goal_fraction=1.0)
CROWDED_WORLDS = WorldDistribution(min_obstacles=5, max_obstacles=5)


def stand_still(state: np.ndarray) -> np.ndarray:
    return np.array([-1.0, 0.0], dtype=np.float32)  # v = 0


def seek_goal(state: np.ndarray) -> np.ndarray:
    """Full speed, turning towards the goal bearing."""
    bearing = float(state[-1]) * math.pi
    return np.array([1.0, np.clip(2.0 * bearing, -1.0, 1.0)], dtype=np.float32)


@pytest.mark.parametrize(
    ("count", "total", "confidence"),
    [(475, 500, 0.95), (0, 500, 0.95), (500, 500, 0.95), (3, 17, 0.95), (12, 40, 0.9)],
)
def test_wilson_interval_matches_statsmodels(count: int, total: int, confidence: float) -> None:
    # reference: statsmodels.stats.proportion.proportion_confint(method="wilson")
    expected = proportion_confint(count, total, alpha=1 - confidence, method="wilson")
    assert wilson_interval(count, total, confidence) == pytest.approx(expected, abs=1e-12)


def test_wilson_interval_rejects_impossible_counts() -> None:
    with pytest.raises(ValueError, match="count"):
        wilson_interval(5, 4)


def test_standing_still_times_out_everywhere() -> None:
    result = evaluate(stand_still, range(10, 14), EMPTY_WORLDS, max_episode_steps=25)
    assert [e.outcome for e in result.episodes] == ["timeout"] * 4
    assert all(e.steps == 25 for e in result.episodes)
    summary = result.summary()
    assert summary["timeout"]["count"] == 4 and summary["success"]["count"] == 0
    assert summary["mean_success_steps"] is None


def test_goal_seeker_reaches_every_goal_in_empty_worlds() -> None:
    result = evaluate(seek_goal, range(5), EMPTY_WORLDS, max_episode_steps=300)
    assert result.count("success") == 5
    assert result.summary()["success"]["ci_high"] == 1.0


def test_counts_match_independent_rollouts() -> None:
    seeds = range(100, 106)
    result = evaluate(seek_goal, seeds, CROWDED_WORLDS, max_episode_steps=120)
    env = NavEnv(
        distribution=CROWDED_WORLDS, max_episode_steps=120, settings=default_nav_settings()
    )
    for seed, episode in zip(seeds, result.episodes, strict=True):
        state, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            state, reward, terminated, truncated, info = env.step(seek_goal(state))
            total += reward
            done = terminated or truncated
        expected = (
            "collision" if info["collision"] else "success" if info["is_success"] else "timeout"
        )
        assert (episode.outcome, episode.steps) == (expected, info["steps"])
        assert episode.episode_return == pytest.approx(total)
    summary = result.summary()
    assert sum(summary[o]["count"] for o in ("success", "collision", "timeout")) == 6


def test_same_seed_same_world() -> None:
    env = NavEnv(distribution=CROWDED_WORLDS, max_episode_steps=50, settings=default_nav_settings())
    assert run_episode(env, seek_goal, 7) == run_episode(env, seek_goal, 7)


def test_summary_rates_and_intervals() -> None:
    episodes = tuple(
        EpisodeOutcome(seed=i, outcome=o, steps=10 + i, episode_return=1.0)
        for i, o in enumerate(["success"] * 7 + ["collision"] * 2 + ["timeout"])
    )
    summary = EvaluationResult(episodes).summary()
    assert summary["success"]["rate"] == 0.7 and summary["collision"]["count"] == 2
    low, high = proportion_confint(7, 10, alpha=0.05, method="wilson")  # statsmodels reference
    assert (summary["success"]["ci_low"], summary["success"]["ci_high"]) == pytest.approx(
        (low, high)
    )
    assert summary["mean_success_steps"] == pytest.approx(np.mean(range(10, 17)))
