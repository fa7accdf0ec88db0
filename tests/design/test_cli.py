"""``xvr design``: the commands end to end, and bad input ends with exit 2 and a clear reason."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from study.cli import main
from tests.fixtures import random_policy


@pytest.fixture(scope="module")
def policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("policy")
    return random_policy(folder)


@pytest.fixture(scope="module")
def design(tmp_path_factory: pytest.TempPathFactory, policy: Path) -> Path:
    out = tmp_path_factory.mktemp("design")
    code = main(
        [
            "design",
            "generate",
            "--seed",
            "5",
            "--out",
            str(out),
            "--policy",
            str(policy),
            "--study-count",
            "8",
        ]
    )
    assert code == 0
    return out


def fails(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    return capsys.readouterr().err


@pytest.mark.slow
def test_generate_writes_the_file_with_the_policy_hash(design: Path, policy: Path) -> None:
    data = json.loads((design / "scenarios.json").read_text())
    recorded = json.loads((policy / "policy.json").read_text())["content_hash"]
    assert data["policy_content_hash"] == recorded
    assert data["seed"] == 5 and len(data["scenarios"]) == 10


@pytest.mark.slow
def test_generate_refuses_to_overwrite_without_force(
    design: Path, policy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = (design / "scenarios.json").read_bytes()
    argv = [
        "design",
        "generate",
        "--seed",
        "6",
        "--out",
        str(design),
        "--policy",
        str(policy),
        "--study-count",
        "4",
    ]
    assert "exists; pass --force to overwrite it" in fails(argv, capsys)
    assert (design / "scenarios.json").read_bytes() == before


@pytest.mark.slow
def test_generate_force_overwrites(tmp_path: Path, policy: Path) -> None:
    argv = [
        "design",
        "generate",
        "--seed",
        "6",
        "--out",
        str(tmp_path),
        "--policy",
        str(policy),
        "--study-count",
        "4",
    ]
    assert main(argv) == 0
    assert main([*argv, "--force"]) == 0


@pytest.mark.parametrize("seed", ["abc", "1.5", "-2"])
def test_non_integer_seed(seed: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = fails(["design", "generate", "--seed", seed, "--out", str(tmp_path)], capsys)
    assert "--seed must be a whole number >= 0" in err


def test_missing_policy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = fails(
        [
            "design",
            "generate",
            "--seed",
            "1",
            "--out",
            str(tmp_path / "o"),
            "--policy",
            str(tmp_path / "none"),
        ],
        capsys,
    )
    assert "policy file" in err and "not found" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_impossible_constraint(
    tmp_path: Path, policy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = fails(
        [
            "design",
            "generate",
            "--seed",
            "1",
            "--out",
            str(tmp_path),
            "--policy",
            str(policy),
            "--min-gap",
            "0.5",
        ],
        capsys,
    )
    assert "impossible generation settings" in err
    assert not (tmp_path / "scenarios.json").exists()


def test_out_must_be_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    file = tmp_path / "x.json"
    file.write_text("{}")
    assert "is a file" in fails(["design", "generate", "--seed", "1", "--out", str(file)], capsys)


@pytest.mark.slow
def test_orders_writes_one_row_per_participant_and_block(design: Path, tmp_path: Path) -> None:
    out = tmp_path / "orders.csv"
    argv = [
        "design",
        "orders",
        "--participants",
        "24",
        "--scenarios",
        str(design / "scenarios.json"),
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 96
    assert {r["study_seed"] for r in rows} == {"5"}
    assert list(rows[0])[:6] == [
        "participant",
        "order_index",
        "study_seed",
        "block_position",
        "condition",
        "scenario_set",
    ]
    assert main(argv) == 2


@pytest.mark.slow
def test_orders_with_a_bad_study_seed(
    design: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = fails(
        [
            "design",
            "orders",
            "--scenarios",
            str(design / "scenarios.json"),
            "--study-seed",
            "x",
            "--out",
            str(tmp_path / "o.csv"),
        ],
        capsys,
    )
    assert "--study-seed must be a whole number" in err


@pytest.mark.slow
def test_show_writes_a_contact_sheet(
    design: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sheet.pdf"
    assert (
        main(
            [
                "design",
                "show",
                "--scenarios",
                str(design / "scenarios.json"),
                "--out",
                str(out),
                "--png",
            ]
        )
        == 0
    )
    assert out.read_bytes().startswith(b"%PDF")
    progress = capsys.readouterr().err  # page by page, not a silent wait
    # the set's summary (stability radii, nearness taus), training, then the 4 sets
    assert "10 scenarios" in progress and "6/6" in progress and "page" in progress
    assert sorted(p.name for p in tmp_path.glob("sheet-*.png")) == [
        f"sheet-{i}.png" for i in range(1, 7)
    ]


def test_ledger_commands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ledger = ["--ledger", str(tmp_path / "l.jsonl")]
    assert main(["design", "assign", *ledger]) == 0
    assert "participant 1: block order None > XAI > Lidar > XAI+Lidar" in capsys.readouterr().out
    assert main(["design", "assign", "--skip-interrupted", "two rooms", *ledger]) == 0
    assert main(["design", "abort", "1", *ledger]) == 2
    assert "abort needs a reason" in capsys.readouterr().err
    assert main(["design", "abort", "1", "--reason", "sick", *ledger]) == 0
    assert main(["design", "complete", "2", *ledger]) == 0
    assert main(["design", "assign", "--participant", "2", *ledger]) == 2
    assert "already completed" in capsys.readouterr().err
    assert (
        main(["design", "assign", "--participant", "2", "--force", "--reason", "redo", *ledger])
        == 0
    )
    capsys.readouterr()
    assert main(["design", "ledger", *ledger]) == 0
    out = capsys.readouterr().out
    assert "next participant 1" in out and "in progress" in out
