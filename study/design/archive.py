"""Scenario sets by content hash: the one a recording was made with, after the shipped one changed.

Every ``session.json`` records ``scenario_set_hash``, the SHA-256 of the
scenario file's bytes it was served with. The trial's ground truth is in the
recording itself (the ``trials`` table's ``importance``), so a new shipped set
changes no recorded number; what an analysis still needs a set for (the
scenes behind the example figures, the nearness baseline) it finds here:
the shipped file, the earlier shipped files kept under
``data/design/archive/<hex>.json`` (named by their hash), or a file the
caller names, whichever has the recorded hash.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

from study.design.scenario_file import DEFAULT_SCENARIOS_PATH, ScenarioSet, load_scenarios
from study.shipped import shipped_path

ARCHIVE_DIR: Path = shipped_path("design", "archive")
"""Earlier shipped scenario files, each named by the hex digest of its bytes."""


def file_hash(path: Path) -> str:
    """``sha256:<hex>`` of a file's bytes, the form ``session.json`` records."""
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


def scenario_file_for(recorded_hash: str, candidates: Iterable[Path] = ()) -> Path | None:
    """The scenario file whose bytes have ``recorded_hash``, or None if none at hand.

    Looks at ``candidates`` (files the user named), the shipped file and the archive.
    """
    archived = ARCHIVE_DIR / f"{recorded_hash.removeprefix('sha256:')}.json"
    for path in (*candidates, DEFAULT_SCENARIOS_PATH, archived):
        if Path(path).is_file() and file_hash(path) == recorded_hash:
            return Path(path)
    return None


def scenario_sets_for(
    recorded_hashes: Iterable[str], candidates: Iterable[Path] = ()
) -> tuple[dict[str, ScenarioSet], list[str]]:
    """Each recorded hash's scenario set, and the hashes none of the files has."""
    named = tuple(candidates)
    found: dict[str, ScenarioSet] = {}
    missing: list[str] = []
    for recorded in sorted(set(recorded_hashes)):
        path = scenario_file_for(recorded, named)
        if path is None:
            missing.append(recorded)
        else:
            found[recorded] = load_scenarios(path)
    return found, missing
