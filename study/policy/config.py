"""The training configuration: ``study/policy/td3.yaml`` loaded into frozen dataclasses.

>>> config = load_training_config()
>>> config.td3.net_arch, config.total_timesteps
((256, 128, 64), 500000)

Every TD3 hyperparameter is passed to Stable-Baselines3 as written; nothing of
TD3 itself is reimplemented here. Loading validates types and keys
(:func:`study.config.build`) and the cross-field rules in :func:`validate`, and
raises :class:`~study.errors.ProtocolError` naming the file and the key.

Seeds: training environment ``i`` is seeded with ``seed + i`` (SB3's
``make_vec_env``); validation world ``j`` with ``validation_seed_start + j``
and held-out test world ``j`` with ``test_seed_start + j``. The three ranges
must not overlap, so no test world is ever seen in training or model selection.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NoReturn

from study.config import build, content_hash, read_yaml_mapping
from study.errors import ProtocolError
from study.nav.worlds import WorldDistribution
from study.shipped import package_file

DEFAULT_CONFIG_PATH = package_file(__package__, "td3.yaml")


@dataclass(frozen=True)
class NoiseConfig:
    """Exploration noise added to the actor's action in network units (SB3 ``action_noise``)."""

    kind: Literal["normal"]
    sigma: float


@dataclass(frozen=True)
class TD3Config:
    """Keyword arguments of ``stable_baselines3.TD3`` (names as SB3 spells them)."""

    net_arch: tuple[int, ...]
    learning_rate: float
    buffer_size: int
    batch_size: int
    gamma: float
    n_steps: int
    tau: float
    train_freq: int
    gradient_steps: int
    learning_starts: int
    policy_delay: int
    target_policy_noise: float
    target_noise_clip: float
    action_noise: NoiseConfig


@dataclass(frozen=True)
class CurriculumStage:
    """From ``from_step`` on, training worlds use these values; ``None`` keeps ``worlds``' value."""

    from_step: int
    min_goal_distance: float | None = None
    max_goal_distance: float | None = None
    min_obstacles: int | None = None
    max_obstacles: int | None = None

    def overrides(self) -> dict[str, Any]:
        """The WorldDistribution fields this stage sets."""
        values = {
            "min_goal_distance": self.min_goal_distance,
            "max_goal_distance": self.max_goal_distance,
            "min_obstacles": self.min_obstacles,
            "max_obstacles": self.max_obstacles,
        }
        return {k: v for k, v in values.items() if v is not None}


@dataclass(frozen=True)
class EvaluationConfig:
    """Periodic validation during training and the held-out test after it."""

    every_steps: int
    validation_episodes: int
    validation_seed_start: int
    test_episodes: int
    test_seed_start: int
    test_worlds: WorldDistribution

    def validation_seeds(self) -> range:
        """Seeds of the validation worlds (model selection during training)."""
        return range(
            self.validation_seed_start, self.validation_seed_start + self.validation_episodes
        )

    def test_seeds(self, episodes: int | None = None) -> range:
        """Seeds of the first ``episodes`` held-out test worlds (default ``test_episodes``)."""
        return range(self.test_seed_start, self.test_seed_start + (episodes or self.test_episodes))


@dataclass(frozen=True)
class TrainingConfig:
    """Everything a training run needs; :attr:`content_hash` identifies the file's content."""

    seed: int
    total_timesteps: int
    n_envs: int
    max_episode_steps: int
    torch_threads: int
    td3: TD3Config
    worlds: WorldDistribution
    curriculum: tuple[CurriculumStage, ...]
    evaluation: EvaluationConfig
    source: str = field(default="", compare=False)
    content_hash: str = field(default="", compare=False)

    def worlds_at(self, step: int) -> WorldDistribution:
        """The training-world distribution in force at environment step ``step``."""
        active = [stage for stage in self.curriculum if stage.from_step <= step]
        if not active:
            return self.worlds
        return dataclasses.replace(self.worlds, **active[-1].overrides())

    def as_dict(self) -> dict[str, Any]:
        """The configuration as plain JSON-able data (for ``policy.json``)."""
        data = dataclasses.asdict(self)
        data.pop("source")
        data.pop("content_hash")
        return data


def load_training_config(path: str | Path = DEFAULT_CONFIG_PATH) -> TrainingConfig:
    """Load and validate a training configuration YAML file."""
    path = Path(path)
    data = read_yaml_mapping(path)
    config = build(TrainingConfig, data, file=str(path))
    validate(config, str(path))
    return dataclasses.replace(config, source=str(path), content_hash=content_hash(data))


def validate(config: TrainingConfig, file: str) -> None:
    """Cross-field checks that types alone cannot express."""

    def fail(key: str, problem: str) -> NoReturn:
        raise ProtocolError(file, key, problem)

    positive = {
        "total_timesteps": config.total_timesteps,
        "n_envs": config.n_envs,
        "max_episode_steps": config.max_episode_steps,
        "torch_threads": config.torch_threads,
        "td3.buffer_size": config.td3.buffer_size,
        "td3.batch_size": config.td3.batch_size,
        "td3.train_freq": config.td3.train_freq,
        "td3.gradient_steps": config.td3.gradient_steps,
        "td3.policy_delay": config.td3.policy_delay,
        "td3.n_steps": config.td3.n_steps,
        "evaluation.every_steps": config.evaluation.every_steps,
        "evaluation.validation_episodes": config.evaluation.validation_episodes,
        "evaluation.test_episodes": config.evaluation.test_episodes,
    }
    for key, value in positive.items():
        if value < 1:
            fail(key, f"must be at least 1, got {value}")
    if not config.td3.net_arch or min(config.td3.net_arch) < 1:
        fail("td3.net_arch", "give one positive layer width per hidden layer")
    if not 0.0 < config.td3.gamma <= 1.0:
        fail("td3.gamma", f"must be in (0, 1], got {config.td3.gamma}")
    if not 0.0 < config.td3.tau <= 1.0:
        fail("td3.tau", f"must be in (0, 1], got {config.td3.tau}")
    if config.td3.action_noise.sigma <= 0.0:
        fail("td3.action_noise.sigma", "must be positive: TD3 explores only through this noise")
    steps = [stage.from_step for stage in config.curriculum]
    if steps != sorted(set(steps)):
        fail("curriculum", "stages must have strictly increasing from_step")
    for i, stage in enumerate(config.curriculum):
        worlds = config.worlds_at(stage.from_step)
        if not 0.0 < worlds.min_goal_distance <= worlds.max_goal_distance:
            fail(f"curriculum[{i}]", "need 0 < min_goal_distance <= max_goal_distance")
        if not 0 <= worlds.min_obstacles <= worlds.max_obstacles:
            fail(f"curriculum[{i}]", "need 0 <= min_obstacles <= max_obstacles")
    ranges = {
        "seed": (config.seed, config.seed + config.n_envs),
        "evaluation.validation_seed_start": (
            config.evaluation.validation_seed_start,
            config.evaluation.validation_seed_start + config.evaluation.validation_episodes,
        ),
        "evaluation.test_seed_start": (
            config.evaluation.test_seed_start,
            config.evaluation.test_seed_start + config.evaluation.test_episodes,
        ),
    }
    names = list(ranges)
    for i, first in enumerate(names):
        for second in names[i + 1 :]:
            (a0, a1), (b0, b1) = ranges[first], ranges[second]
            if a0 < b1 and b0 < a1:
                fail(second, f"its seed range overlaps that of '{first}'; move it apart")
