"""``xvr serve --participant next`` while a participant is interrupted: the console's rule.

In-process and before anything loads: the policy folder given does not exist, so a
start that gets past the ledger's check ends at the loading, with that error.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from study.cli import main
from study.design.ledger import Ledger
from study.server.ownership import live_holder


def serve_next(tmp_path: Path, *extra: str) -> list[str]:
    """One data folder for every call: a refused serve releases the study's lock."""
    return [
        "serve", "--study", "day1", "--participant", "next", "--port", "0",
        "--data-dir", str(tmp_path / "raw"), "--ledger", str(tmp_path / "day1.jsonl"),
        "--policy", str(tmp_path / "no-policy"), *extra,
    ]  # fmt: skip


def test_next_is_refused_while_a_participant_is_interrupted_naming_it_and_what_to_do(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ledger = Ledger(tmp_path / "day1.jsonl")
    ledger.assign(1)  # P001's session was killed: in progress in the ledger
    assert main(serve_next(tmp_path)) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("xvr serve: error: P001 is still in progress in the order ledger")
    assert "xvr serve --study day1 --participant 1 --resume" in line
    assert "xvr design abort 1 --study day1 --reason TEXT" in line
    assert "--skip-interrupted REASON" in line and "policy" not in line  # before the loading
    assert ledger.state().in_progress == (1,) and len(ledger.events()) == 1


def test_next_with_skip_interrupted_and_a_reason_gets_past_the_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    Ledger(tmp_path / "day1.jsonl").assign(1)
    assert main(serve_next(tmp_path, "--skip-interrupted", " ")) == 2
    assert "--skip-interrupted needs a reason" in capsys.readouterr().err
    assert main(serve_next(tmp_path, "--skip-interrupted", "P001 returns at 3 pm")) == 2
    captured = capsys.readouterr()
    assert "in progress" not in captured.err and "policy" in captured.err  # the loading failed
    assert captured.out.startswith("xvr serve: starting; loading")


def test_skip_interrupted_is_for_next_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = serve_next(tmp_path, "--skip-interrupted", "why")
    argv[argv.index("next")] = "4"
    assert main(argv) == 2
    assert "--skip-interrupted applies to --participant next only" in capsys.readouterr().err


def test_a_refused_serve_frees_the_study_for_the_next_start_in_this_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Refused after it took the study's lock (the interrupted check, the loading): the
    lock is released, so a script or test that starts again is not told the study is busy."""
    Ledger(tmp_path / "day1.jsonl").assign(1)
    for _ in range(2):
        assert main(serve_next(tmp_path)) == 2
        error = capsys.readouterr().err
        assert "still in progress" in error and "already served" not in error
    assert main(serve_next(tmp_path, "--skip-interrupted", "P001 returns at 3 pm")) == 2
    assert "policy" in capsys.readouterr().err  # refused at the loading, after the lock
    assert main(serve_next(tmp_path)) == 2
    assert "already served" not in capsys.readouterr().err
    assert live_holder(tmp_path / "raw", "day1") is None
