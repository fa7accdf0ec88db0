"""One data root for everything xvr writes: ./data, or XVR_DATA_ROOT / --data-root."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import study
from study import data_root
from study.cli import main
from study.design.ledger import default_ledger_path


@pytest.fixture(autouse=True)
def no_data_root_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(data_root.ENVIRONMENT_VARIABLE, raising=False)


def test_the_default_root_is_data_in_the_working_directory_with_reports_beside_it() -> None:
    assert data_root.root() == Path("data")
    folders = [data_root.raw(), data_root.ledgers(), data_root.certificates(), data_root.reports()]
    assert folders == [
        Path("data/raw"),
        Path("data/ledger"),
        Path("data/certs"),
        Path("reports"),
    ]
    assert [data_root.policy(), data_root.design()] == [Path("data/policy"), Path("data/design")]


def test_the_environment_variable_moves_every_folder(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(data_root.ENVIRONMENT_VARIABLE, "/srv/lab-data")
    assert data_root.raw() == Path("/srv/lab-data/raw")
    assert data_root.ledgers() == Path("/srv/lab-data/ledger")
    assert data_root.reports() == Path("/srv/lab-data/reports")
    monkeypatch.setenv(data_root.ENVIRONMENT_VARIABLE, "  ")
    assert data_root.root() == Path("data")  # blank is unset
    assert data_root.reports() == Path("reports")


def test_the_ledger_follows_the_working_directory_never_the_package(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["design", "assign", "--study", "lab"]) == 0
    assert (tmp_path / "data" / "ledger" / "lab.jsonl").is_file()
    package = Path(study.__file__).resolve().parent
    assert not default_ledger_path("lab").resolve().is_relative_to(package.parent)


def test_data_root_option_holds_for_the_command_only(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    root = tmp_path / "elsewhere"
    assert main(["--data-root", str(root), "design", "assign", "--study", "lab"]) == 0
    assert (root / "ledger" / "lab.jsonl").is_file()
    assert not (tmp_path / "data").exists()
    assert data_root.ENVIRONMENT_VARIABLE not in os.environ  # restored after the command


def test_the_option_wins_over_the_variable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv(data_root.ENVIRONMENT_VARIABLE, str(tmp_path / "from-variable"))
    assert main(["--data-root", str(tmp_path / "from-option"), "design", "assign"]) == 0
    assert list((tmp_path / "from-option" / "ledger").glob("*.jsonl"))
    assert not (tmp_path / "from-variable").exists()
    assert os.environ[data_root.ENVIRONMENT_VARIABLE] == str(tmp_path / "from-variable")


@pytest.mark.parametrize("how", ["option", "variable"])
def test_a_data_root_that_is_a_file_is_refused_before_anything_is_written(
    how: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    taken = tmp_path / "notes.txt"
    taken.write_text("not a folder")
    if how == "variable":
        monkeypatch.setenv(data_root.ENVIRONMENT_VARIABLE, str(taken))
        argv = ["design", "assign"]
    else:
        argv = ["--data-root", str(taken), "design", "assign"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    expected = "--data-root" if how == "option" else data_root.ENVIRONMENT_VARIABLE
    assert f"{expected} {taken} is a file; pass a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
