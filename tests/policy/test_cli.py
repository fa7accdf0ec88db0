"""``xvr policy``: evaluate a policy folder; refuse to overwrite a shipped policy."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from study.cli import main
from study.policy.config import load_training_config
from tests.fixtures import random_policy


@pytest.fixture
def policy_folder(tmp_path: Path) -> Path:
    config = load_training_config().as_dict()
    config["max_episode_steps"] = 40  # a random actor mostly times out: keep episodes short
    return random_policy(tmp_path / "policy", config=config)


def test_evaluate_writes_counts_and_intervals(policy_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "evaluation.json"
    code = main(
        ["policy", "evaluate", "--policy", str(policy_folder), "--episodes", "3", "--out", str(out)]
    )
    assert code == 0
    summary = json.loads(out.read_text())
    assert summary["episodes"] == 3
    assert sum(summary[o]["count"] for o in ("success", "collision", "timeout")) == 3
    assert summary["worlds"]["obstacles"] == 5 and summary["worlds"]["max_episode_steps"] == 40
    assert summary["worlds"]["seed_start"] == load_training_config().evaluation.test_seed_start
    for outcome in ("success", "collision", "timeout"):
        assert 0.0 <= summary[outcome]["ci_low"] <= summary[outcome]["rate"]
        assert summary[outcome]["rate"] <= summary[outcome]["ci_high"] <= 1.0


def test_train_refuses_to_replace_a_policy(
    policy_folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = (policy_folder / "actor.pt").read_bytes()
    code = main(["policy", "train", "--out", str(policy_folder), "--timesteps", "10"])
    assert code == 2
    assert "--force" in capsys.readouterr().err
    assert (policy_folder / "actor.pt").read_bytes() == before


def test_evaluate_needs_a_positive_episode_count(
    policy_folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["policy", "evaluate", "--policy", str(policy_folder), "--episodes", "0"]) == 2
    assert "--episodes" in capsys.readouterr().err
