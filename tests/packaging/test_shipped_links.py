"""The shipped files are the repository's own: study/shipped/ links to them, it holds no copies."""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import pytest

from study import shipped
from study.design import DEFAULT_SCENARIOS_PATH
from study.errors import StudyError
from study.policy.files import DEFAULT_POLICY_DIR
from study.protocol import DEFAULT_PROTOCOL_PATH
from study.sansio.codec import SCHEMAS_DIR

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("shipped_path", "repository_path"),
    [
        (shipped.STUDY_PROTOCOL, "protocols/study.yaml"),
        (shipped.SCHEMAS, "protocols/schemas"),
        (shipped.POLICY_DIR, "data/policy"),
        (shipped.SCENARIOS_FILE, "data/design/scenarios.json"),
    ],
)
def test_each_shipped_path_is_the_repository_file(shipped_path: Path, repository_path: str) -> None:
    assert shipped_path.exists()
    assert shipped_path.resolve() == (REPO / repository_path).resolve()


def test_the_shipped_package_holds_only_links_and_its_module() -> None:
    folder = REPO / "study" / "shipped"
    entries = {p.name: p for p in folder.iterdir() if p.name != "__pycache__"}
    assert sorted(entries) == ["__init__.py", "design", "policy", "protocols"]
    assert all(p.is_symlink() for name, p in entries.items() if name != "__init__.py")


def test_every_loader_defaults_to_the_shipped_files() -> None:
    assert DEFAULT_PROTOCOL_PATH == shipped.STUDY_PROTOCOL
    assert SCHEMAS_DIR == shipped.SCHEMAS
    assert DEFAULT_POLICY_DIR == shipped.POLICY_DIR
    assert DEFAULT_SCENARIOS_PATH == shipped.SCENARIOS_FILE


def test_a_package_imported_from_a_zip_is_refused_with_what_to_do(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive = tmp_path / "zipped.zip"
    with zipfile.ZipFile(archive, "w") as zipped:
        zipped.writestr("zipped_package/__init__.py", "")
        zipped.writestr("zipped_package/settings.yaml", "a: 1\n")
    monkeypatch.syspath_prepend(str(archive))
    with pytest.raises(StudyError, match=r"inside an archive .* install xvr with pip"):
        shipped.package_file("zipped_package", "settings.yaml")
    monkeypatch.delitem(sys.modules, "zipped_package")
