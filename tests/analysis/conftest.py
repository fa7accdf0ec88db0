"""A small synthetic study shared by the analysis tests (written once per session)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from analysis.synthetic import write_synthetic_study
from study.design.archive import file_hash
from study.design.scenario_file import DEFAULT_SCENARIOS_PATH, load_scenarios

N_PARTICIPANTS = 8


@pytest.fixture(scope="session")
def synthetic_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A read-only synthetic study folder (copy it with ``study_copy`` before changing it)."""
    return write_synthetic_study(
        tmp_path_factory.mktemp("raw"),
        N_PARTICIPANTS,
        seed=11,
        scenarios=load_scenarios(),
        scenario_set_hash=file_hash(DEFAULT_SCENARIOS_PATH),
    )


@pytest.fixture
def study_copy(synthetic_study: Path, tmp_path: Path) -> Path:
    """A private copy of the synthetic study that a test may modify."""
    target = tmp_path / "raw" / synthetic_study.name
    shutil.copytree(synthetic_study, target)
    return target
