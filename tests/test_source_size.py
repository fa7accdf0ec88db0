"""No source file of the project is over 600 lines: a longer one is split along its seams.

Counted: the Python and JavaScript the project writes (``study``, ``analysis``, ``tests``,
``benchmarks``, ``docs``), not the vendored libraries it serves (``static/vendor/``).
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("study", "analysis", "tests", "benchmarks", "docs")
SUFFIXES = frozenset({".py", ".js", ".mjs"})
MAX_LINES = 600


def source_files() -> list[Path]:
    return sorted(
        path
        for folder in FOLDERS
        for path in (ROOT / folder).rglob("*")
        if path.suffix in SUFFIXES and "vendor" not in path.parts and path.is_file()
    )


def test_no_source_file_is_over_600_lines() -> None:
    files = source_files()
    assert any(p.name == "app.js" for p in files)  # the JavaScript is counted too
    long = {
        str(path.relative_to(ROOT)): count
        for path in files
        if (count := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}, f"split these along their seams (at most {MAX_LINES} lines): {long}"
