"""The order test files are handed to ``make test``'s two workers: the longest first.

``make test`` runs ``pytest -n 2 --dist loadfile --no-loadscope-reorder``: each file goes
whole to one worker, in the order collected. A long file handed out last keeps one core
busy while the other has nothing left to do, so the files that take longest (measured:
``benchmarks/README.md``, how long the test tiers take) go first, longest first, then
every other file with a test marked ``slow``, then the rest, which fill both workers
to the end. (pytest-xdist's own order, most tests per file first, put the one-test
browser sessions last.) Within a file the order stays as written, and so does every
test: only the order of the files changes.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

LONGEST_FIRST = (
    "tests/client/test_session_xr.py",
    "tests/test_benchmarks.py",
    "tests/client/test_session_desktop.py",
    "tests/client/test_recovery.py",
    "tests/packaging/test_wheel.py",
    "tests/client/test_scene.py",
    "tests/server/test_cli.py",
    "tests/console/test_resume_in_browser.py",
    "tests/analysis/test_pipeline.py",
    "tests/sim/test_faults.py",
    "tests/policy/test_training.py",
    "tests/analysis/test_cli.py",
    "tests/console/test_browser.py",
    "tests/server/test_fuzz.py",
)
"""The longest test files on the project's machine, longest first (``make test``, measured)."""


def file_rank(items: list[pytest.Item]) -> dict[Path, tuple[int, int]]:
    """Each file's place: (0, k) for the k-th of :data:`LONGEST_FIRST`, (1, 0) for another
    file with a ``slow`` test, (2, 0) for the rest."""
    longest = {REPO / name: k for k, name in enumerate(LONGEST_FIRST)}
    rank: dict[Path, tuple[int, int]] = {}
    for item in items:
        path = item.path
        if path in longest:
            rank[path] = (0, longest[path])
        elif item.get_closest_marker("slow") is not None:
            rank[path] = (1, 0)
        else:
            rank.setdefault(path, (2, 0))
    return rank


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest files first (a stable sort: files stay whole, their tests in order)."""
    rank = file_rank(items)
    items.sort(key=lambda item: rank[item.path])
