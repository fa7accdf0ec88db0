"""The command line's wording: every option says what it is, every
command that takes a study checks its name, and xvr serve says what it loads before it waits."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from study.cli import build_parser, main


def options(parser: argparse.ArgumentParser, command: str) -> list[tuple[str, argparse.Action]]:
    found = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found += options(sub, f"{command} {name}")
        elif action.dest != "help":
            found.append((command, action))
    return found


def test_every_option_of_every_command_has_help() -> None:
    missing = [
        f"{command} {'/'.join(action.option_strings) or action.dest}"
        for command, action in options(build_parser(), "xvr")
        if not action.help
    ]
    assert missing == []


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--study", "../evil", "--participants", "1"],
        ["serve", "--study", "../evil"],
        ["serve", "--study", ""],
        ["design", "assign", "--study", "../evil"],
    ],
)
def test_every_command_that_takes_a_study_checks_its_name(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert "cannot be a folder name" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_serve_says_what_it_loads_before_the_wait(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main([
        "serve", "--study", "loading", "--port", "0", "--data-dir", str(tmp_path / "raw"),
        "--policy", str(tmp_path / "no-policy"), "--ledger", str(tmp_path / "l.jsonl"),
    ])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 2 and "policy" in captured.err  # the load failed, after ...
    first = captured.out.splitlines()[0]
    assert first.startswith("xvr serve: starting; loading the server, the protocol")  # says so
    assert "the policy" in first and "no-policy" in first


@pytest.mark.parametrize("bad", ["0", "-3", "inf", "nan"])
def test_simulate_refuses_a_clock_speed_that_is_no_clock_before_writing(
    bad: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--study", "pilot", "--participants", "1", "--clock-speed", bad]) == 2
    assert "--clock-speed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
