"""A small study for the network tests: a reduced protocol, synthetic scenarios, a random policy."""

from __future__ import annotations

from pathlib import Path

import pytest

from study.server.launch import StudyInputs
from tests.fixtures import reduced_protocol, synthetic_inputs


@pytest.fixture
def small_study(tmp_path: Path) -> StudyInputs:
    return synthetic_inputs(reduced_protocol(tmp_path, trials_per_block=2))
