"""Benchmark: the 24-participant simulated study (``xvr simulate``) end to end.

Run ``PYTHONPATH=. python benchmarks/bench_simulate.py [--participants 24] [--synthetic]``.
It uses the shipped scenario file and policy when they exist (exactly what
``xvr simulate`` runs), else (or with ``--synthetic``) the same-size synthetic
study of :mod:`tests.fixtures`. Prints the wall time, CPU time of this
process and the summary; results go in benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import asyncio
import resource
import tempfile
import time
from pathlib import Path

from study.design import DEFAULT_SCENARIOS_PATH
from study.policy.network import DEFAULT_POLICY_DIR
from study.sim.study import SimulationSettings, simulate_async
from tests.fixtures import synthetic_inputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=24)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--synthetic", action="store_true")
    parser.add_argument(
        "--clock-speed", type=float, default=None, help="as xvr simulate (default: the study's)"
    )
    args = parser.parse_args()
    shipped = DEFAULT_SCENARIOS_PATH.is_file() and (DEFAULT_POLICY_DIR / "actor.pt").is_file()
    inputs = None if shipped and not args.synthetic else synthetic_inputs(study="demo")
    with tempfile.TemporaryDirectory() as folder:
        settings = SimulationSettings(
            study="demo",
            participants=args.participants,
            out=Path(folder) / "demo",
            clock_speed=args.clock_speed,
        )
        started = time.perf_counter()
        report = asyncio.run(simulate_async(settings, inputs=inputs, workers=args.workers))
        wall = time.perf_counter() - started
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(report.summary())
    print(
        f"inputs: {'synthetic' if inputs is not None else 'shipped'}; wall {wall:.1f} s; "
        f"CPU server process {own.ru_utime + own.ru_stime:.1f} s, "
        f"headset workers {children.ru_utime + children.ru_stime:.1f} s"
    )


if __name__ == "__main__":
    main()
