"""``xvr --version``: the package version and what a recorded session is compared against."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import study
from study.cli import main
from study.policy.network import load_policy
from study.protocol import load_protocol
from study.sansio.codec import PROTOCOL_VERSION

REPO = Path(__file__).resolve().parents[1]


def test_version_names_package_headset_protocol_study_protocol_and_policy(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    protocol = load_protocol()
    policy_hash = load_policy().content_hash  # recomputed from actor.pt's weights
    assert capsys.readouterr().out.splitlines() == [
        f"xvr {study.__version__}",
        f"headset protocol {PROTOCOL_VERSION}",
        f"study protocol {protocol.name} {protocol.content_hash}",
        f"shipped policy {policy_hash}",
    ]


def test_the_package_version_is_written_once() -> None:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert project["project"]["dynamic"] == ["version"]
    assert "version" not in project["project"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "study.__version__"}
