"""Short TD3 runs: the smoke run ships a loadable policy, and one seed gives one actor."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from study.errors import PolicyError
from study.policy.config import CurriculumStage, TrainingConfig
from study.policy.network import PAPER_NET_ARCH, load_policy
from study.policy.training import (
    TRAINING_LOG_COLUMNS,
    Curriculum,
    StopRequest,
    build_model,
    make_training_env,
    train,
    train_and_ship,
)
from tests.policy.conftest import tiny_config


@pytest.mark.slow
def test_one_seed_gives_identical_actors_and_another_seed_does_not(
    tiny: TrainingConfig,
) -> None:
    # SB3's own determinism check: train twice with one seed, compare parameters
    first = train(tiny, progress=False)
    second = train(tiny, progress=False)
    other = train(dataclasses.replace(tiny, seed=tiny.seed + 10), progress=False)
    assert first.timesteps == second.timesteps == tiny.total_timesteps
    for key, value in first.final_state.items():
        torch.testing.assert_close(value, second.final_state[key], rtol=0, atol=0)
    assert any(not torch.equal(v, other.final_state[k]) for k, v in first.final_state.items())


@pytest.mark.slow
def test_smoke_run_ships_a_loadable_policy(tmp_path: Path) -> None:
    config = tiny_config(2000, learning_starts=500)
    out = tmp_path / "policy"
    metadata = train_and_ship(config, out, label="smoke", progress=False)
    assert sorted(p.name for p in out.iterdir()) == [
        "actor.pt",
        "evaluation.json",
        "policy.json",
        "training_log.csv",
        "validation_log.csv",
    ]
    assert not (tmp_path / "policy.partial").exists()

    loaded = load_policy(out)
    assert loaded.content_hash == metadata["content_hash"]
    stored = json.loads((out / "policy.json").read_text())
    assert stored["total_timesteps"] == 2000 and stored["seed"] == config.seed
    assert stored["config"]["td3"]["net_arch"] == list(PAPER_NET_ARCH)
    assert set(stored["versions"]) >= {"stable_baselines3", "torch"}
    assert stored["evaluation"]["held_out"]["episodes"] == 4
    assert stored["evaluation"]["held_out_facing_goal"]["worlds"]["facing_goal_fraction"] == 1.0
    assert stored["steps_per_s"] > 0 and stored["wall_time_s"] > 0

    with (out / "training_log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == TRAINING_LOG_COLUMNS
    assert len(rows) > 10
    for row in rows:
        assert int(row["success"]) + int(row["collision"]) + int(row["timeout"]) == 1
        assert 1 <= int(row["length"]) <= config.max_episode_steps
    assert [int(r["episode"]) for r in rows] == list(range(1, len(rows) + 1))

    evaluation = json.loads((out / "evaluation.json").read_text())
    assert evaluation["content_hash"] == loaded.content_hash
    assert len(evaluation["held_out"]["outcomes"]) == 4

    states = torch.rand(32, 17)
    actions = loaded.actor(states).detach().numpy()
    assert actions.shape == (32, 2) and np.all(np.abs(actions) <= 1.0)


@pytest.mark.slow
def test_curriculum_reaches_the_wrapped_env(tiny: TrainingConfig) -> None:
    stage = CurriculumStage(from_step=200, min_goal_distance=1.0, max_goal_distance=1.2)
    config = dataclasses.replace(tiny, curriculum=(stage,))
    env = make_training_env(config)
    assert env.get_attr("distribution") == [config.worlds] * config.n_envs
    model = build_model(config, env)
    model.learn(total_timesteps=300, callback=Curriculum(config))
    near = dataclasses.replace(config.worlds, min_goal_distance=1.0, max_goal_distance=1.2)
    assert env.get_attr("distribution") == [near] * config.n_envs
    env.close()


@pytest.mark.slow
def test_stop_request_ships_the_best_actor_labelled_as_stopped(
    tmp_path: Path, tiny: TrainingConfig
) -> None:
    stop = StopRequest()
    stop.requested = True  # as if Ctrl-C came before the first step
    out = tmp_path / "policy"
    metadata = train_and_ship(tiny, out, label="full run", progress=False, stop=stop)
    assert metadata["stopped_early"] is True
    assert metadata["total_timesteps"] < tiny.total_timesteps
    assert metadata["label"].startswith("full run; stopped early at")
    assert load_policy(out).content_hash == metadata["content_hash"]
    assert not (tmp_path / "policy.partial").exists()


@pytest.mark.slow
@pytest.mark.subprocess
def test_a_second_run_into_the_same_folder_is_refused_while_the_first_runs(
    tmp_path: Path, tiny: TrainingConfig
) -> None:
    """Two runs sharing ``<out>.partial`` would move each other's logs; the lock refuses."""
    import subprocess
    import sys

    staging = tmp_path / "policy.partial"
    staging.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, sys, time; f = open(sys.argv[1], 'w'); "
            "fcntl.flock(f, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(60)",
            str(staging / ".lock"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        with pytest.raises(PolicyError, match="another `xvr policy train` is writing"):
            train_and_ship(tiny, tmp_path / "policy", label="smoke", progress=False)
        assert not (tmp_path / "policy").exists()
    finally:
        holder.kill()
        holder.wait()
    metadata = train_and_ship(tiny, tmp_path / "policy", label="smoke", progress=False)
    assert load_policy(tmp_path / "policy").content_hash == metadata["content_hash"]
