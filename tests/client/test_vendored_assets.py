"""The participant client's vendored assets are the versions package-lock.json pins."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VENDOR = ROOT / "study" / "client" / "static" / "vendor"
NODE_MODULES = ROOT / "node_modules"

# vendored file -> the file of the npm package it was copied from
VENDORED = {
    "three/three.module.js": ("three", "build/three.module.js"),
    "three/three.core.js": ("three", "build/three.core.js"),
    "three/LICENSE": ("three", "LICENSE"),
    "fonts/LICENSE-Inter": ("@fontsource/inter", "LICENSE"),
}
VENDORED |= {
    f"fonts/{font}": ("@fontsource/inter", f"files/{font}")
    for font in ("inter-latin-400-normal.woff2", "inter-latin-600-normal.woff2")
}


def _locked_version(package: str) -> str:
    lock = json.loads((ROOT / "package-lock.json").read_text())
    return str(lock["packages"][f"node_modules/{package}"]["version"])


def test_three_is_the_issue_pinned_minor() -> None:
    assert _locked_version("three").startswith("0.187.")


@pytest.mark.skipif(not NODE_MODULES.is_dir(), reason="no node_modules: `make test` runs npm ci")
@pytest.mark.parametrize("vendored", sorted(VENDORED))
def test_vendored_file_matches_the_locked_package(vendored: str) -> None:
    package, inner = VENDORED[vendored]
    installed = NODE_MODULES / package
    installed_version = json.loads((installed / "package.json").read_text())["version"]
    assert installed_version == _locked_version(package), "node_modules is stale: run `npm ci`"
    assert (VENDOR / vendored).read_bytes() == (installed / inner).read_bytes(), (
        f"{vendored} differs from {package}@{installed_version}/{inner}: copy it again"
    )


@pytest.mark.parametrize("script", sorted(p.name for p in (VENDOR / "three").glob("*.js")))
def test_each_vendored_script_has_its_compressed_copy(script: str) -> None:
    # served to gzip clients in place of the script (study/client/__init__.py)
    path = VENDOR / "three" / script
    packed = path.with_name(script + ".gz")
    assert packed.is_file() and gzip.decompress(packed.read_bytes()) == path.read_bytes(), (
        f"{packed} is missing or stale: run `gzip -9 -n -k -f {path.relative_to(ROOT)}`"
    )
