"""``xvr serve --participant next`` while a participant is interrupted: the console's rule.

In-process and before anything loads: the policy folder given does not exist, so a
start that gets past the ledger's check ends at the loading, with that error.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from study.cli import main
from study.design.ledger import Ledger


def serve_next(tmp_path: Path, *extra: str) -> list[str]:
    """Each call with a data folder of its own: a refused serve in this process keeps its
    study lock until the process ends (a command line exits at once)."""
    raw = tmp_path / f"raw{len(list(tmp_path.glob('raw*')))}"
    raw.mkdir()
    return [
        "serve", "--study", "day1", "--participant", "next", "--port", "0",
        "--data-dir", str(raw), "--ledger", str(tmp_path / "day1.jsonl"),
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
