"""``make test``'s file order (tests/conftest.py): the longest files first, files kept whole."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.conftest import LONGEST_FIRST, REPO, file_rank, pytest_collection_modifyitems


@dataclass
class Item:
    """What the ordering reads of a collected test: its file and whether it is marked slow."""

    path: Path
    slow: bool = False

    def get_closest_marker(self, name: str) -> object | None:
        return pytest.mark.slow if name == "slow" and self.slow else None


def test_every_longest_file_is_there() -> None:
    missing = [name for name in LONGEST_FIRST if not (REPO / name).is_file()]
    assert not missing, f"renamed or removed: update LONGEST_FIRST in tests/conftest.py {missing}"
    assert len(set(LONGEST_FIRST)) == len(LONGEST_FIRST)


def test_longest_files_first_then_slow_files_then_the_rest_each_file_whole() -> None:
    fast, slow = REPO / "tests" / "a_fast.py", REPO / "tests" / "b_slow.py"
    longest, second = REPO / LONGEST_FIRST[0], REPO / LONGEST_FIRST[1]
    items = [
        Item(fast), Item(slow), Item(slow, slow=True), Item(second), Item(fast), Item(longest),
    ]  # fmt: skip
    order = list(items)
    pytest_collection_modifyitems(order)  # type: ignore[arg-type]
    assert [item.path for item in order] == [longest, second, slow, slow, fast, fast]
    assert order[2:4] == items[1:3]  # a file's tests keep their order
    # One slow test makes its file a slow one, wherever it stands in the file.
    assert file_rank(items)[slow] == (1, 0)  # type: ignore[arg-type]
