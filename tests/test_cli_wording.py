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


def every_parser(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    found = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # an alias is the same parser
                found += every_parser(sub)
    return found


def fail(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as raised:
        build_parser().parse_args(argv)
    assert raised.value.code == 2
    return capsys.readouterr().err


def test_a_mistyped_subcommand_gets_that_commands_usage_and_a_suggestion(
    capsys: pytest.CaptureFixture[str],
) -> None:
    err = fail(["design", "asign"], capsys)
    assert err.startswith("usage: xvr design ") and "did you mean 'assign'?" in err
    err = fail(["powr"], capsys)
    assert err.startswith("usage: xvr ") and "did you mean 'power'?" in err
    err = fail(["power", "--dv", "taux"], capsys)
    assert err.startswith("usage: xvr power ") and "did you mean 'tau'?" in err


def test_an_unknown_option_is_refused_by_its_subcommand_with_the_nearest_option(
    capsys: pytest.CaptureFixture[str],
) -> None:
    err = fail(["design", "assign", "--studdy", "pilot"], capsys)
    assert err.startswith("usage: xvr design assign ")
    assert "xvr design assign: error: unrecognized arguments: --studdy pilot" in err
    assert "did you mean --study?" in err
    err = fail(["serve", "--data-root", "x"], capsys)  # a top-level option after the command
    assert err.startswith("usage: xvr serve ") and "unrecognized arguments: --data-root" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "ledger", "--prot", "p.yaml"],
        ["serve", "--prot", "p.yaml"],
        ["demo", "--part", "2"],
    ],
)
def test_options_are_never_abbreviated(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    err = fail(argv, capsys)  # not silently --protocol / --participants
    assert f"unrecognized arguments: {argv[-2]}" in err and "did you mean --p" in err


def test_analyse_is_analyze() -> None:
    parser = build_parser()
    british, american = parser.parse_args(["analyse", "d"]), parser.parse_args(["analyze", "d"])
    assert british.func is american.func and british.data_dir == american.data_dir


def help_texts(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.Action, str]]:
    formatter = parser._get_formatter()
    return [
        (parser.prog, action, formatter._expand_help(action) if action.help else "")
        for action in parser._actions
        if action.help not in (None, argparse.SUPPRESS) and action.dest != "help"
        and not isinstance(action, argparse._SubParsersAction)
    ]  # fmt: skip


def test_every_help_shows_each_default_once() -> None:
    twice, missing = [], []
    for parser in every_parser(build_parser()):
        for prog, action, text in help_texts(parser):
            name = "/".join(action.option_strings) or action.dest
            if text.lower().count("default") > 1:
                twice.append(f"{prog} {name}: {text}")
            shown = action.default not in (None, False, [], argparse.SUPPRESS)
            if shown and "default" not in text.lower():
                missing.append(f"{prog} {name}: {text}")
    assert twice == [] and missing == []
    serve = next(p for p in every_parser(build_parser()) if p.prog == "xvr serve").format_help()
    serve = " ".join(serve.split())
    assert "(default: 127.0.0.1)" in serve and "(default: 8765)" in serve


def test_help_names_no_path_an_installed_user_lacks() -> None:
    import re

    import study

    repository = re.compile(r"\b(study|protocols|analysis|tests|docs|data)/")
    package = str(Path(study.__file__).parent)
    found = []
    for parser in every_parser(build_parser()):
        text = parser.format_help()
        found += [f"{parser.prog}: {m.group(0)}" for m in repository.finditer(text)]
        if package in text.replace("\n", ""):
            found.append(f"{parser.prog}: {package}")
    assert found == []


@pytest.mark.parametrize("port", ["70000", "-5", "http"])
def test_a_port_out_of_range_is_refused_as_it_is_parsed(
    port: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as refused:  # as it is parsed: before the loading, the imports
        main(["serve", "--port", port])
    assert refused.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # not even "xvr serve: starting; loading ..."
    last = captured.err.strip().splitlines()[-1]
    assert last.startswith(f"xvr serve: error: argument --port: {port!r} is not a port")
    assert "0 for any free port" in last


def test_a_full_disk_at_start_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno
    import os

    from study.server.ownership import StudyLock

    def full(lock: StudyLock) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(lock.path))

    monkeypatch.setattr(StudyLock, "_write", full)  # the first write of xvr serve
    code = main([
        "serve", "--study", "full", "--port", "0", "--data-dir", str(tmp_path / "raw"),
        "--ledger", str(tmp_path / "l.jsonl"),
    ])  # fmt: skip
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and line.startswith("xvr serve: error: No space left on device (")
    assert ".xvr-serve.lock" in line and "the disk is full: free some space" in line
