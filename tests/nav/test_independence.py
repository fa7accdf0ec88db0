"""The navigation world is the lowest layer: it knows nothing of the study protocol."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

ALLOWED_OUTSIDE_NAV = {"study", "study.errors", "study.config"}
"""The package root, the error hierarchy and the YAML loader (nav's own ``catalog.yaml``)."""

LIST_STUDY_MODULES = """
import json, pkgutil, importlib, sys
import study.nav
for module in pkgutil.walk_packages(study.nav.__path__, "study.nav."):
    importlib.import_module(module.name)
print(json.dumps(sorted(name for name in sys.modules if name.split(".")[0] == "study")))
"""


@pytest.mark.subprocess
def test_importing_every_nav_module_loads_nothing_of_the_study_above_it() -> None:
    result = subprocess.run(
        [sys.executable, "-c", LIST_STUDY_MODULES], capture_output=True, text=True, check=True
    )
    loaded = set(json.loads(result.stdout))
    outside = {name for name in loaded if not name.startswith("study.nav")}
    assert "study.nav.render" in loaded, "the probe imported every nav module"
    assert outside <= ALLOWED_OUTSIDE_NAV, (
        f"study.nav pulls in {sorted(outside - ALLOWED_OUTSIDE_NAV)}"
    )
