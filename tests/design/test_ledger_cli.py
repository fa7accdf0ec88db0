"""``xvr design`` ledger commands: study names, participant spellings, wording,
as the command line runs them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from study.cli import build_parser, main
from study.design.ledger import (
    Ledger,
    LedgerEvent,
    Status,
    event_line,
    replay,
    uncovered_orders,
)


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("name", ["../evil", "", " ", "a/b", ".hidden"])
def test_a_study_name_that_is_no_plain_folder_is_refused_by_every_ledger_command(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for action in (["assign"], ["complete", "1"], ["abort", "1", "--reason", "x"], ["ledger"]):
        code, _, err = run(["design", *action, "--study", name], capsys)
        assert code == 2 and "cannot be a folder name" in err, (action, err)
    assert list(tmp_path.rglob("*.jsonl")) == []  # nothing written anywhere (the data root is here)


def test_participants_are_spelled_as_serve_and_the_console_spell_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ledger = ["--ledger", str(tmp_path / "l.jsonl")]
    assert run(["design", "assign", "--participant", "P002", *ledger], capsys)[0] == 0
    code, out, _ = run(["design", "complete", "P002", *ledger], capsys)
    assert code == 0 and "participant 2: completed" in out
    assert run(["design", "assign", "--participant", "p3", *ledger], capsys)[0] == 0
    assert run(["design", "abort", "003", "--reason", "left", *ledger], capsys)[0] == 0
    code, _, err = run(["design", "complete", "P0", *ledger], capsys)
    assert code == 2 and "not like P007 or 7" in err
    state = Ledger(tmp_path / "l.jsonl").state()
    assert state.status(2) is Status.COMPLETED and state.status(3) is Status.FREE


def test_a_refusal_names_the_options_and_an_aborted_rerun_is_not_called_free(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ledger = ["--ledger", str(tmp_path / "l.jsonl")]
    run(["design", "assign", *ledger], capsys)
    run(["design", "complete", "1", *ledger], capsys)
    code, _, err = run(["design", "assign", "--participant", "1", *ledger], capsys)
    assert code == 2 and "--force --reason TEXT" in err
    forced = ["design", "assign", "--participant", "1", "--force", "--reason", "lost data"]
    assert run([*forced, *ledger], capsys)[0] == 0
    code, out, _ = run(["design", "abort", "1", "--reason", "fire alarm", *ledger], capsys)
    assert code == 0 and "free again" not in out
    assert "stays completed" in out
    assert Ledger(tmp_path / "l.jsonl").state().status(1) is Status.COMPLETED
    run(["design", "assign", *ledger], capsys)  # participant 2
    code, out, _ = run(["design", "abort", "2", "--reason", "declined", *ledger], capsys)
    assert "the number is free again" in out


def test_the_ledger_warns_about_orders_no_completed_session_covers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "l.jsonl"
    events = [LedgerEvent("t", "assign", p) for p in range(1, 26)]
    events += [LedgerEvent("t", "complete", p) for p in range(1, 26) if p != 24]
    path.write_text("".join(json.dumps(event_line(e)) + "\n" for e in events))
    state = replay(events)
    assert len(state.completed) == 24
    assert uncovered_orders(state, 24) == [(23, (24,))]  # 24 sessions, 23 orders
    code, out, _ = run(["design", "ledger", "--ledger", str(path)], capsys)
    assert code == 0
    assert "warning: block order 24 of 24 is not covered by a completed session" in out
    assert "participant 24 is still in progress" in out and "xvr design abort 24" in out
    complete = replay([*events, LedgerEvent("t", "complete", 24)])
    assert uncovered_orders(complete, 24) == []


def test_every_ledger_option_says_what_it_is() -> None:
    parser = build_parser()
    design = next(a for a in parser._subparsers._group_actions[0].choices["design"]._actions
                  if a.dest == "design_command")  # fmt: skip
    for name, sub in design.choices.items():
        for action in sub._actions:
            if action.dest != "help":
                assert action.help, f"xvr design {name} {action.option_strings or action.dest}"


def test_a_refused_complete_or_assign_leaves_no_ledger_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "ledger" / "l.jsonl"
    for action in (["complete", "3"], ["abort", "3", "--reason", "x"],
                   ["assign", "--participant", "3", "--force"]):  # fmt: skip
        code, _, err = run(["design", *action, "--ledger", str(path)], capsys)
        assert code == 2 and err.count("\n") == 1, (action, err)
    assert not path.parent.exists()


@pytest.mark.subprocess
def test_a_reader_that_stops_early_gets_no_traceback(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    path = tmp_path / "l.jsonl"
    events = [LedgerEvent("t", "assign", p) for p in range(1, 2000)]
    path.write_text("".join(json.dumps(event_line(e)) + "\n" for e in events))
    repository = Path(__file__).resolve().parents[2]
    process = subprocess.Popen(
        [sys.executable, "-m", "study.cli", "design", "ledger", "--ledger", str(path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=repository,
        env={**os.environ, "PYTHONPATH": str(repository)},
    )  # fmt: skip
    assert process.stdout is not None and process.stderr is not None
    process.stdout.close()  # as `| head -1` does once it has its line: before xvr writes
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141 and err == ""  # 128 + SIGPIPE, as a C tool ends


def test_assign_is_refused_while_a_participant_is_interrupted_unless_skipped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ledger = ["--ledger", str(tmp_path / "l.jsonl"), "--study", "day1"]
    assert run(["design", "assign", *ledger], capsys)[0] == 0  # P001, then interrupted
    code, _, err = run(["design", "assign", *ledger], capsys)
    assert code == 2 and "P001 is still in progress in the order ledger of day1" in err
    assert "--participant 1 --resume" in err and "xvr design abort 1" in err
    code, out, _ = run(["design", "assign", "--skip-interrupted", "returns later", *ledger], capsys)
    assert code == 0 and out.startswith("participant 2: block order")
    code, out, _ = run(["design", "ledger", *ledger], capsys)
    assert "next participant 3 (once P001, P002, in progress, are resumed or aborted)" in out
    skipped = Ledger(tmp_path / "l.jsonl").events()[-1]
    assert skipped.reason == "skipped the interrupted P001: returns later"
    code, _, err = run(["design", "assign", "--participant", "5", "--skip-interrupted", "x",
                        *ledger], capsys)  # fmt: skip
    assert code == 2 and "--skip-interrupted applies to the next number only" in err
