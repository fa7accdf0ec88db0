"""The README's lab install: the tested pins travel with the wheel, and pip uses them."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def install_blocks() -> list[str]:
    """The code blocks of the README's "Installing (a lab's machine)" section."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Installing (a lab's machine)", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```\n(.*?)```", section, flags=re.S)


def test_the_pins_are_copied_beside_the_wheel_and_every_install_uses_that_copy() -> None:
    build, lab = install_blocks()[:2]
    assert "pip wheel --no-deps -w dist ." in build and "cp constraints.txt dist/" in build
    installs = [line for line in lab.splitlines() if " install " in line]
    assert installs and all("-c dist/constraints.txt" in line for line in installs)
    assert not re.search(r"-c constraints\.txt", lab)  # a lab's machine has no checkout


def test_the_long_install_is_explained() -> None:
    text = README.read_text(encoding="utf-8")
    assert "The install takes minutes" in text and "torch" in text and "-v" in text
