"""``--bench-smoke``: run each benchmark once on tiny counts, to show it still runs.

``tests/test_benchmarks.py`` (part of ``make test``) passes it with
``--benchmark-disable``; figures are never read from such a run.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--bench-smoke",
        action="store_true",
        help="tiny counts: check that every benchmark runs, measure nothing",
    )


@pytest.fixture
def bench_smoke(request: pytest.FixtureRequest) -> bool:
    """True under ``--bench-smoke``: a benchmark then uses its tiny counts."""
    return bool(request.config.getoption("--bench-smoke"))
