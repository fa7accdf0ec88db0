"""TD3 training with Stable-Baselines3, configured from a :class:`TrainingConfig`.

SB3 does all of TD3; this module only builds its inputs (vectorised envs,
noise, network sizes) from the configuration and attaches callbacks for the
parts SB3 leaves to the user: a tqdm progress bar, a per-episode CSV log, the
goal-distance curriculum and periodic validation that keeps the best actor.

Import cost: this module imports SB3 and torch; the CLI imports it lazily.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import json
import platform
import shutil
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import gymnasium
import numpy as np
import stable_baselines3
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from study.errors import PolicyError
from study.nav.env import NavEnv
from study.policy.config import TrainingConfig
from study.policy.evaluation import (
    EvaluationResult,
    actor_policy,
    evaluate,
    held_out_evaluation,
)
from study.policy.network import ACTOR_FILE, METADATA_FILE, ActorNetwork, save_policy
from study.protocol import default_nav_settings

TRAINING_LOG_FILE = "training_log.csv"
VALIDATION_LOG_FILE = "validation_log.csv"
EVALUATION_FILE = "evaluation.json"
CHECKPOINT_DIR = "checkpoint"
TRAINING_LOG_COLUMNS = (
    "episode",
    "wall_s",
    "timesteps",
    "env",
    "return",
    "length",
    "success",
    "collision",
    "timeout",
    "max_goal_distance",
)
VALIDATION_LOG_COLUMNS = ("timesteps", "episodes", "success", "collision", "timeout", "best")


def make_training_env(config: TrainingConfig) -> VecEnv:
    """``n_envs`` Monitor-wrapped NavEnvs in one DummyVecEnv; env ``i`` seeded ``seed + i``.

    The world is the shipped study protocol's (sensor, limits, reward): the policy is trained
    for the study it serves.
    """
    return make_vec_env(
        NavEnv,
        n_envs=config.n_envs,
        seed=config.seed,
        vec_env_cls=DummyVecEnv,
        env_kwargs={
            "settings": default_nav_settings(),
            "distribution": config.worlds_at(0),
            "max_episode_steps": config.max_episode_steps,
        },
    )


def build_model(config: TrainingConfig, env: VecEnv) -> TD3:
    """SB3's TD3 with the configured hyperparameters and explicit Gaussian exploration noise."""
    td3 = config.td3
    action_size = env.action_space.shape[0]  # type: ignore[index]
    noise = NormalActionNoise(
        mean=np.zeros(action_size), sigma=np.full(action_size, td3.action_noise.sigma)
    )
    return TD3(
        "MlpPolicy",
        env,
        learning_rate=td3.learning_rate,
        buffer_size=td3.buffer_size,
        learning_starts=td3.learning_starts,
        batch_size=td3.batch_size,
        tau=td3.tau,
        gamma=td3.gamma,
        n_steps=td3.n_steps,
        train_freq=td3.train_freq,
        gradient_steps=td3.gradient_steps,
        action_noise=noise,
        policy_delay=td3.policy_delay,
        target_policy_noise=td3.target_policy_noise,
        target_noise_clip=td3.target_noise_clip,
        policy_kwargs={"net_arch": list(td3.net_arch)},
        seed=config.seed,
        device="cpu",
        verbose=0,
    )


def actor_state(model: TD3) -> dict[str, torch.Tensor]:
    """A detached copy of the actor's ``mu`` parameters (the keys of ``ActorNetwork.mu``)."""
    return {k: v.detach().clone() for k, v in model.actor.mu.state_dict().items()}


class EpisodeLog(BaseCallback):
    """Writes one CSV row per finished training episode and keeps recent outcomes."""

    def __init__(self, stream: IO[str] | None, config: TrainingConfig, window: int = 100) -> None:
        super().__init__()
        self.writer = csv.writer(stream) if stream is not None else None
        self.stream = stream
        self.config = config
        self.episodes = 0
        self.recent: deque[tuple[bool, bool]] = deque(maxlen=window)
        self.began = time.perf_counter()
        if self.writer is not None:
            self.writer.writerow(TRAINING_LOG_COLUMNS)

    def _on_step(self) -> bool:
        max_goal = self.config.worlds_at(self.num_timesteps).max_goal_distance
        for env_index, (done, info) in enumerate(
            zip(self.locals["dones"], self.locals["infos"], strict=True)
        ):
            if not done:
                continue
            self.episodes += 1
            success, collision = bool(info["is_success"]), bool(info["collision"])
            self.recent.append((success, collision))
            if self.writer is not None:
                self.writer.writerow(
                    (
                        self.episodes,
                        f"{time.perf_counter() - self.began:.1f}",
                        self.num_timesteps,
                        env_index,
                        f"{info['episode']['r']:.6f}",
                        info["episode"]["l"],
                        int(success),
                        int(collision),
                        int(bool(info["timeout"])),
                        max_goal,
                    )
                )
        if self.stream is not None and self.episodes % 50 == 0:
            self.stream.flush()
        return True

    def recent_rates(self) -> tuple[float, float]:
        """Success and collision rates over the last ``window`` episodes."""
        if not self.recent:
            return 0.0, 0.0
        outcomes = np.array(self.recent, dtype=float)
        return float(outcomes[:, 0].mean()), float(outcomes[:, 1].mean())


class Curriculum(BaseCallback):
    """Switches the training worlds' goal distances at each stage's ``from_step``."""

    def __init__(self, config: TrainingConfig) -> None:
        super().__init__()
        self.config = config
        self.current = config.worlds_at(0)

    def _on_step(self) -> bool:
        wanted = self.config.worlds_at(self.num_timesteps)
        if wanted != self.current:
            # set_wrapper_attr reaches NavEnv through the Monitor wrapper
            self.training_env.env_method("set_wrapper_attr", "distribution", wanted)
            self.current = wanted
        return True


@dataclass(frozen=True)
class Validation:
    """One periodic validation result."""

    timesteps: int
    result: EvaluationResult


class PeriodicValidation(BaseCallback):
    """Evaluates the deterministic actor every ``every_steps`` and keeps the best one.

    Best = highest success rate, then lowest collision rate, then the later one.
    """

    def __init__(
        self, config: TrainingConfig, stream: IO[str] | None, checkpoint: Path | None = None
    ) -> None:
        super().__init__()
        self.config = config
        self.checkpoint = checkpoint
        self.writer = csv.writer(stream) if stream is not None else None
        self.stream = stream
        self.history: list[Validation] = []
        self.best_state: dict[str, torch.Tensor] | None = None
        self.best: Validation | None = None
        self.seconds = 0.0
        self.next_at = config.evaluation.every_steps
        if self.writer is not None:
            self.writer.writerow(VALIDATION_LOG_COLUMNS)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_at:
            self.next_at += self.config.evaluation.every_steps
            self.validate()
        return True

    def _on_training_end(self) -> None:
        if not self.history or self.history[-1].timesteps != self.num_timesteps:
            self.validate()

    def validate(self) -> None:
        began = time.perf_counter()
        model: TD3 = self.model  # type: ignore[assignment]
        result = evaluate(
            actor_policy(model.actor.mu),
            self.config.evaluation.validation_seeds(),
            self.config.evaluation.test_worlds,
            max_episode_steps=self.config.max_episode_steps,
        )
        validation = Validation(self.num_timesteps, result)
        self.history.append(validation)
        score = (result.rate("success"), -result.rate("collision"))
        is_best = self.best is None or score >= (
            self.best.result.rate("success"),
            -self.best.result.rate("collision"),
        )
        if is_best:
            self.best, self.best_state = validation, actor_state(model)
            if self.checkpoint is not None:
                save_policy(
                    self.checkpoint,
                    self.best_state,
                    {
                        "label": f"checkpoint: best validated actor at {self.num_timesteps} steps",
                        "architecture": architecture_of(model),
                        "validation": result.summary(),
                    },
                )
        if self.writer is not None and self.stream is not None:
            self.writer.writerow(
                (
                    self.num_timesteps,
                    len(result.episodes),
                    result.rate("success"),
                    result.rate("collision"),
                    result.rate("timeout"),
                    int(is_best),
                )
            )
            self.stream.flush()
        self.seconds += time.perf_counter() - began


class StopRequest:
    """A flag the CLI's signal handler sets to end training early but cleanly."""

    def __init__(self) -> None:
        self.requested = False


class StopOnRequest(BaseCallback):
    """Ends ``learn`` at the next step once the :class:`StopRequest` is set (SB3: return False)."""

    def __init__(self, stop: StopRequest) -> None:
        super().__init__()
        self.stop = stop

    def _on_step(self) -> bool:
        return not self.stop.requested


class ProgressBar(BaseCallback):
    """A tqdm bar over environment steps with recent success and collision rates."""

    def __init__(self, total: int, log: EpisodeLog, validation: PeriodicValidation) -> None:
        super().__init__()
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="step", smoothing=0.05, dynamic_ncols=True)
        self.log = log
        self.validation = validation

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        if self.n_calls % 250 == 0:
            success, collision = self.log.recent_rates()
            postfix = {"succ": f"{success:.2f}", "coll": f"{collision:.2f}"}
            if self.validation.history:
                postfix["val"] = f"{self.validation.history[-1].result.rate('success'):.2f}"
            self.bar.set_postfix(postfix, refresh=False)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


@dataclass(frozen=True)
class TrainingRun:
    """What a finished training run produced (:func:`train_and_ship` writes its files)."""

    config: TrainingConfig
    model: TD3
    final_state: dict[str, torch.Tensor]
    best_state: dict[str, torch.Tensor]
    best: Validation
    history: tuple[Validation, ...]
    timesteps: int
    learn_seconds: float
    validation_seconds: float

    @property
    def steps_per_second(self) -> float:
        """Environment steps per second of training, validation time excluded."""
        return self.timesteps / (self.learn_seconds - self.validation_seconds)


def train(
    config: TrainingConfig,
    *,
    log_stream: IO[str] | None = None,
    validation_stream: IO[str] | None = None,
    progress: bool = True,
    stop: StopRequest | None = None,
    checkpoint: Path | None = None,
) -> TrainingRun:
    """Train TD3 for ``config.total_timesteps`` environment steps and validate periodically.

    ``stop`` ends training early (then validated once more and returned as
    usual); ``checkpoint`` is a folder where each new best actor is saved.
    """
    torch.set_num_threads(config.torch_threads)
    env = make_training_env(config)
    model = build_model(config, env)
    episode_log = EpisodeLog(log_stream, config)
    validation = PeriodicValidation(config, validation_stream, checkpoint)
    callbacks: list[BaseCallback] = [Curriculum(config), episode_log, validation]
    if stop is not None:
        callbacks.insert(0, StopOnRequest(stop))
    if progress:
        callbacks.append(ProgressBar(config.total_timesteps, episode_log, validation))
    began = time.perf_counter()
    model.learn(total_timesteps=config.total_timesteps, callback=CallbackList(callbacks))
    seconds = time.perf_counter() - began
    env.close()
    assert validation.best is not None and validation.best_state is not None
    return TrainingRun(
        config=config,
        model=model,
        final_state=actor_state(model),
        best_state=validation.best_state,
        best=validation.best,
        history=tuple(validation.history),
        timesteps=model.num_timesteps,
        learn_seconds=seconds,
        validation_seconds=validation.seconds,
    )


def architecture_of(model: TD3) -> dict[str, Any]:
    """The ``architecture`` entry of ``policy.json`` for a TD3 model's actor."""
    return {
        "state_size": model.observation_space.shape[0],  # type: ignore[index]
        "action_size": model.action_space.shape[0],  # type: ignore[index]
        "net_arch": list(model.actor.net_arch),
    }


def versions() -> dict[str, str]:
    """Versions of the software that shaped the policy."""
    return {
        "python": platform.python_version(),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
    }


def run_metadata(run: TrainingRun, *, label: str, architecture: dict[str, Any]) -> dict[str, Any]:
    """The ``policy.json`` content of a run (without evaluation; the caller adds it)."""
    return {
        "label": label,
        "architecture": architecture,
        "algorithm": "TD3 (stable-baselines3 MlpPolicy)",
        "config": run.config.as_dict(),
        "config_file": Path(run.config.source).name if run.config.source else None,
        "config_hash": run.config.content_hash,
        "seed": run.config.seed,
        "total_timesteps": run.timesteps,
        "stopped_early": run.timesteps < run.config.total_timesteps,
        "selected": {
            "rule": "best validation success rate, then lowest collision rate",
            "timesteps": run.best.timesteps,
            "validation": run.best.result.summary(),
        },
        "validation_history": [
            {
                "timesteps": v.timesteps,
                **{o: v.result.rate(o) for o in ("success", "collision", "timeout")},
            }
            for v in run.history
        ],
        "wall_time_s": round(run.learn_seconds, 1),
        "validation_time_s": round(run.validation_seconds, 1),
        "steps_per_s": round(run.steps_per_second, 1),
        "machine": {"cpus": _cpu_count(), "torch_threads": run.config.torch_threads},
        "versions": versions(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def _cpu_count() -> int:
    import os

    return os.cpu_count() or 1


def with_timesteps(config: TrainingConfig, timesteps: int) -> TrainingConfig:
    """The same configuration with a different run length (for short runs)."""
    return dataclasses.replace(config, total_timesteps=timesteps)


def train_and_ship(
    config: TrainingConfig,
    out: Path,
    *,
    label: str,
    test_episodes: int | None = None,
    progress: bool = True,
    stop: StopRequest | None = None,
) -> dict[str, Any]:
    """Train, test the selected actor on the held-out worlds and write the policy folder.

    Files are written to ``<out>.partial`` first and moved into ``out`` only
    when everything succeeded, so an interrupted run never leaves a policy
    folder whose logs and actor disagree. A second run for the same ``out``
    is refused while the first holds the staging folder's lock. Returns the
    ``policy.json`` content.
    """
    staging = out.with_name(out.name + ".partial")
    with _exclusive_staging(staging):
        return _train_into(config, out, staging, label, test_episodes, progress, stop)


@contextlib.contextmanager
def _exclusive_staging(staging: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``staging`` (created if needed) for one training run."""
    staging.mkdir(parents=True, exist_ok=True)
    lock = (staging / ".lock").open("w")  # removed with the folder when the run ships
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise PolicyError(
                f"another `xvr policy train` is writing to {staging}; "
                "wait for it to finish or choose another --out"
            ) from None
        yield
    finally:
        lock.close()


def _train_into(
    config: TrainingConfig,
    out: Path,
    staging: Path,
    label: str,
    test_episodes: int | None,
    progress: bool,
    stop: StopRequest | None,
) -> dict[str, Any]:
    with (
        (staging / TRAINING_LOG_FILE).open("w", newline="") as log,
        (staging / VALIDATION_LOG_FILE).open("w", newline="") as validation,
    ):
        run = train(
            config,
            log_stream=log,
            validation_stream=validation,
            progress=progress,
            stop=stop,
            checkpoint=staging / CHECKPOINT_DIR,
        )
    architecture = architecture_of(run.model)
    actor = ActorNetwork(
        architecture["state_size"], architecture["action_size"], config.td3.net_arch
    )
    actor.mu.load_state_dict(run.best_state)
    actor.eval()
    tests = {
        "held_out": held_out_evaluation(actor, config, episodes=test_episodes, progress=progress),
        "held_out_facing_goal": held_out_evaluation(
            actor, config, episodes=test_episodes, facing_goal=True, progress=progress
        ),
    }
    if run.timesteps < config.total_timesteps:
        label = f"{label}; stopped early at {run.timesteps} of {config.total_timesteps} steps"
    metadata = run_metadata(run, label=label, architecture=architecture)
    metadata["evaluation"] = {
        name: {k: v for k, v in test.items() if k != "outcomes"} for name, test in tests.items()
    }
    digest = save_policy(staging, run.best_state, metadata)
    (staging / EVALUATION_FILE).write_text(
        json.dumps({"content_hash": digest, **tests}, indent=2, sort_keys=True) + "\n"
    )
    out.mkdir(parents=True, exist_ok=True)
    for name in (
        TRAINING_LOG_FILE,
        VALIDATION_LOG_FILE,
        EVALUATION_FILE,
        ACTOR_FILE,
        METADATA_FILE,
    ):
        (staging / name).replace(out / name)
    shutil.rmtree(staging)
    return {**metadata, "content_hash": digest}
