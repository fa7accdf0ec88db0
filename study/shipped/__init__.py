"""The files xvr ships: the study protocol, the headset schemas, the trained policy, the scenarios.

In the repository they live where the layout puts them (``protocols/``,
``data/policy/``, ``data/design/``); this package holds relative symlinks to
those folders, so the repository keeps one copy of each file and the wheel
packs the same bytes as package data (``[tool.setuptools.package-data]`` in
``pyproject.toml``; ``tests/packaging/`` builds the wheel and compares). Every
reader finds them through :mod:`importlib.resources`, so an installed ``xvr``
needs no checkout. Nothing is ever written here: see :mod:`study.data_root`.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from study.errors import StudyError


def package_file(package: str, *parts: str) -> Path:
    """The file-system path of a file or folder shipped in ``package``, e.g. ``catalog.yaml``.

    Every package file is found this way. The loaders (YAML, JSON,
    ``torch.load``, the web server's static routes) take paths, so a package
    imported from a zip archive, whose files have none, is refused with what to do.
    """
    resource = files(package).joinpath(*parts)
    if not isinstance(resource, Path):
        raise StudyError(
            f"the shipped file {'/'.join(parts)} is inside an archive ({resource}); "
            "install xvr with pip into a virtual environment so its files are on disk"
        )
    return resource


def shipped_path(*parts: str) -> Path:
    """A file or folder of this package, e.g. ``shipped_path("policy")``."""
    return package_file(__name__, *parts)


STUDY_PROTOCOL: Path = shipped_path("protocols", "study.yaml")
"""The study protocol (``protocols/study.yaml``)."""

SCHEMAS: Path = shipped_path("protocols", "schemas")
"""The JSON Schemas of the wire formats: ``headset/``, ``server/``, ``console/``."""

POLICY_DIR: Path = shipped_path("policy")
"""The trained policy, ``actor.pt`` and ``policy.json`` (``data/policy/``)."""

SCENARIOS_FILE: Path = shipped_path("design", "scenarios.json")
"""The scenario set (``data/design/scenarios.json``)."""
