"""Shipped-policy files: save/load round trip, load errors, and the shipped actor itself."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from study.errors import PolicyError
from study.policy.network import (
    ACTOR_FILE,
    METADATA_FILE,
    PAPER_NET_ARCH,
    load_policy,
    random_actor,
    save_policy,
)

ARCHITECTURE = {"state_size": 17, "action_size": 2, "net_arch": list(PAPER_NET_ARCH)}


@pytest.mark.slow
def test_round_trip_keeps_parameters_and_metadata(tmp_path: Path) -> None:
    actor = random_actor()
    digest = save_policy(tmp_path, actor.mu.state_dict(), {"architecture": ARCHITECTURE, "seed": 3})
    loaded = load_policy(tmp_path)
    assert loaded.content_hash == digest
    assert loaded.metadata["seed"] == 3 and loaded.metadata["content_hash"] == digest
    states = torch.rand(50, 17)
    torch.testing.assert_close(loaded.actor(states), actor(states), rtol=0, atol=0)
    torch.testing.assert_close(
        loaded.actor.pre_activation(states), actor.pre_activation(states), rtol=0, atol=0
    )


@pytest.mark.parametrize("missing", [ACTOR_FILE, METADATA_FILE])
def test_missing_file_says_how_to_get_one(tmp_path: Path, missing: str) -> None:
    save_policy(tmp_path, random_actor().mu.state_dict(), {"architecture": ARCHITECTURE})
    (tmp_path / missing).unlink()
    with pytest.raises(PolicyError, match=rf"{missing} not found.*xvr policy train"):
        load_policy(tmp_path)


def test_changed_actor_fails_the_content_hash(tmp_path: Path) -> None:
    save_policy(tmp_path, random_actor(0).mu.state_dict(), {"architecture": ARCHITECTURE})
    metadata = (tmp_path / METADATA_FILE).read_text()
    save_policy(tmp_path, random_actor(1).mu.state_dict(), {"architecture": ARCHITECTURE})
    (tmp_path / METADATA_FILE).write_text(metadata)  # hash of actor 0, parameters of actor 1
    with pytest.raises(PolicyError, match="does not match the content hash"):
        load_policy(tmp_path)


def test_wrong_architecture_is_a_policy_error(tmp_path: Path) -> None:
    save_policy(tmp_path, random_actor().mu.state_dict(), {"architecture": ARCHITECTURE})
    metadata = json.loads((tmp_path / METADATA_FILE).read_text())
    metadata["architecture"]["net_arch"] = [64, 64]
    (tmp_path / METADATA_FILE).write_text(json.dumps(metadata))
    with pytest.raises(PolicyError, match="do not match"):
        load_policy(tmp_path)


def test_shipped_policy_loads_and_acts_in_range() -> None:
    policy = load_policy()
    assert policy.metadata["architecture"] == ARCHITECTURE
    assert policy.metadata["config"]["td3"]["net_arch"] == list(PAPER_NET_ARCH)
    assert {"held_out", "held_out_facing_goal"} <= set(policy.metadata["evaluation"])
    torch.manual_seed(0)
    states = torch.rand(1000, 17)
    states[:, -1] = states[:, -1] * 2 - 1  # bearing in [-1, 1]
    actions = policy.actor(states).detach()
    assert actions.shape == (1000, 2)
    assert bool(((actions >= -1) & (actions <= 1)).all())
