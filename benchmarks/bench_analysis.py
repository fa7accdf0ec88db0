"""Benchmarks of ``xvr analyze`` on synthetic studies of 24 and 1,000 participants.

Run as a script for the table in ``benchmarks/README.md`` (wall and CPU time
of the whole command in a fresh process, report included)::

    nice -n 10 .venv/bin/python benchmarks/bench_analysis.py [--participants 24 1000] [--repeats 3]

or through pytest-benchmark (in-process, imports warm; the 1,000-participant
case is marked slow because writing its data takes minutes)::

    .venv/bin/python -m pytest benchmarks/bench_analysis.py --benchmark-enable --benchmark-only

The data are written once by :func:`analysis.synthetic.write_synthetic_study`
with the design's scenario ids, so all four figures are drawn.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from analysis.synthetic import write_synthetic_study
from study.cli import main
from study.design.archive import file_hash
from study.design.scenario_file import DEFAULT_SCENARIOS_PATH, load_scenarios

XVR = Path(sys.executable).with_name("xvr")


def _study(root: Path, participants: int) -> Path:
    return write_synthetic_study(
        root,
        participants,
        seed=1,
        scenarios=load_scenarios(),
        scenario_set_hash=file_hash(DEFAULT_SCENARIOS_PATH),  # as a real session records it
    )


@pytest.fixture(scope="module")
def study_24(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _study(tmp_path_factory.mktemp("raw24"), 24)


@pytest.fixture(scope="module")
def study_1000(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _study(tmp_path_factory.mktemp("raw1000"), 1000)


def test_analyze_24_participants_with_report(benchmark, study_24: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    args = ["analyze", str(study_24), "--out", str(tmp_path / "out"), "--quiet"]
    assert benchmark.pedantic(main, args=(args,), rounds=3, iterations=1) == 0


@pytest.mark.slow
def test_analyze_1000_participants_with_report(benchmark, study_1000: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    args = ["analyze", str(study_1000), "--out", str(tmp_path / "out"), "--quiet"]
    assert benchmark.pedantic(main, args=(args,), rounds=1, iterations=1) == 0


def time_command(study: Path, out: Path) -> tuple[float, float]:
    """Wall and CPU (user + system of the child) seconds of one ``xvr analyze`` process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(
        [str(XVR), "analyze", str(study), "--out", str(out), "--quiet"],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, nargs="+", default=[24, 1000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--data",
        type=Path,
        default=None,
        help="reuse synthetic studies under this folder (written if missing)",
    )
    args = parser.parse_args()
    root = args.data or Path(tempfile.mkdtemp(prefix="bench-analysis-"))
    print("| participants | wall median (s) | wall min (s) | CPU median (s) | runs |")
    print("| --- | --- | --- | --- | --- |")
    for n in args.participants:
        study = root / f"n{n}" / "immersive-xai"
        if not study.is_dir():
            _study(root / f"n{n}", n)
        runs = [time_command(study, root / f"out{n}") for _ in range(args.repeats)]
        walls, cpus = [w for w, _ in runs], [c for _, c in runs]
        print(
            f"| {n} | {statistics.median(walls):.1f} | {min(walls):.1f} | "
            f"{statistics.median(cpus):.1f} | {len(runs)} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
