"""The repository stands alone: its code and docs cite no document it does not ship.

Outside documents (the specification the project started from, an issue tracker's
numbers) are gone for the next reader; a reference says what it means where it stands
or points at the repository's own docs.
"""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

AREAS = ("study", "analysis", "docs", "protocols", "tests", "benchmarks")
TOP_FILES = ("README.md", "ARCHITECTURE.md", "CONTRIBUTING.md", "Makefile", "pyproject.toml")
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".js", ".mjs", ".html", ".json", ".toml", ""}

# Spelled in pieces so that this file does not match itself.
OUTSIDE_REFERENCE = re.compile(
    r"\b" + "SP" + r"EC\b"  # the specification's section numbers
    r"|\b[Ii]ssue" + r" \d"  # a tracker's issue numbers
    r"|\.\./" + "shared"  # the folder beside the checkout
)


SKIPPED_FOLDERS = {"vendor", "__pycache__", "artifacts", "node_modules"}


def source_files() -> list[Path]:
    """The repository's own text files in ``AREAS`` and ``TOP_FILES`` (vendored code aside)."""
    files = [REPO / name for name in TOP_FILES]
    for area in AREAS:
        files += [
            path
            for path in sorted((REPO / area).rglob("*"))
            if path.is_file()
            and path.suffix in SUFFIXES
            and not SKIPPED_FOLDERS & set(path.relative_to(REPO).parts)
        ]
    return files


def test_no_code_or_doc_cites_a_document_the_repository_does_not_ship() -> None:
    found = [
        f"{path.relative_to(REPO)}:{number}: {line.strip()}"
        for path in source_files()
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if OUTSIDE_REFERENCE.search(line)
    ]
    assert not found, "say what the reference means, or point at docs/:\n" + "\n".join(found)
