"""The training YAML loads into validated frozen dataclasses."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from study.errors import ProtocolError
from study.nav.worlds import WorldDistribution
from study.policy.config import DEFAULT_CONFIG_PATH, load_training_config
from study.policy.network import PAPER_NET_ARCH


def write_variant(tmp_path: Path, change: dict) -> Path:
    data = yaml.safe_load(DEFAULT_CONFIG_PATH.read_text())
    for dotted, value in change.items():
        *parents, key = dotted.split(".")
        node = data
        for parent in parents:
            node = node[parent]
        node[key] = value
    path = tmp_path / "td3.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_shipped_config_holds_the_spec_values() -> None:
    config = load_training_config()
    assert config.td3.net_arch == PAPER_NET_ARCH
    assert config.total_timesteps == 500_000
    assert config.td3.action_noise.kind == "normal" and config.td3.action_noise.sigma > 0
    assert config.evaluation.test_episodes >= 500
    assert config.evaluation.test_worlds.min_obstacles == 5
    assert config.evaluation.test_worlds.max_obstacles == 5
    assert config.content_hash.startswith("sha256:")
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.seed = 2  # type: ignore[misc]


def test_unknown_key_names_file_and_key(tmp_path: Path) -> None:
    path = write_variant(tmp_path, {"td3.learning_rat": 0.1})
    with pytest.raises(ProtocolError, match=r"td3\.yaml: at 'td3\.learning_rat': unknown key"):
        load_training_config(path)


def test_wrong_type_is_an_error(tmp_path: Path) -> None:
    path = write_variant(tmp_path, {"td3.batch_size": "large"})
    with pytest.raises(ProtocolError, match=r"td3\.batch_size.*integer"):
        load_training_config(path)


def test_test_seeds_must_not_overlap_training_seeds(tmp_path: Path) -> None:
    path = write_variant(tmp_path, {"evaluation.test_seed_start": 0, "seed": 2})
    with pytest.raises(ProtocolError, match="overlaps"):
        load_training_config(path)


def test_exploration_noise_must_be_positive(tmp_path: Path) -> None:
    path = write_variant(tmp_path, {"td3.action_noise.sigma": 0.0})
    with pytest.raises(ProtocolError, match="sigma"):
        load_training_config(path)


def test_curriculum_stages_override_the_base_worlds(tmp_path: Path) -> None:
    stages = [
        {"from_step": 0, "max_goal_distance": 3.0, "max_obstacles": 3},
        {"from_step": 1000},
    ]
    config = load_training_config(write_variant(tmp_path, {"curriculum": stages}))
    early, late = config.worlds_at(0), config.worlds_at(1000)
    assert (early.max_goal_distance, early.max_obstacles) == (3.0, 3)
    assert early.min_goal_distance == config.worlds.min_goal_distance
    assert late == config.worlds
    assert isinstance(late, WorldDistribution)


def test_curriculum_must_increase(tmp_path: Path) -> None:
    stages = [{"from_step": 10}, {"from_step": 5}]
    with pytest.raises(ProtocolError, match="increasing"):
        load_training_config(write_variant(tmp_path, {"curriculum": stages}))


def test_seed_ranges_are_disjoint() -> None:
    config = load_training_config()
    training = set(range(config.seed, config.seed + config.n_envs))
    validation = set(config.evaluation.validation_seeds())
    test = set(config.evaluation.test_seeds())
    assert not training & validation and not training & test and not validation & test
    assert len(test) == config.evaluation.test_episodes
