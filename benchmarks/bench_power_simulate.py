"""Benchmark: ``xvr power --simulate``: whole simulated studies through the analysis, in a pool.

Run ``PYTHONPATH=. python benchmarks/bench_power_simulate.py [--studies 20] [--participants 24]
[--workers 2]``. It loads the shipped inputs once (timed apart), then simulates and
analyses the studies as ``xvr power --simulate`` does, and prints the wall time of
each part, the load average before and after (``os.getloadavg``) and the rejection
table. Results go in benchmarks/README.md ("Power by simulation").
"""

from __future__ import annotations

import argparse
import os
import resource
import time

from analysis.power_sim_cli import markdown, paper_matches, rejection_table, simulate_studies
from study.server.opening import load_inputs
from study.sim.inprocess import PlannedStudy
from study.sim.participant import load_model


def cpu_seconds() -> float:
    """User + system CPU of this process and of its finished children (the pool's workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studies", type=int, default=20)
    parser.add_argument("--participants", type=int, default=24)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    load_before = os.getloadavg()
    started = time.perf_counter()
    planned = PlannedStudy.of(load_inputs("power-simulation"), args.participants)
    loaded = time.perf_counter()
    cpu_at_load = cpu_seconds()
    seeds = range(args.studies)
    outcomes = simulate_studies(
        planned, load_model(), list(seeds), workers=args.workers, progress=False
    )
    done = time.perf_counter()
    cpu_loaded, cpu_done = cpu_at_load, cpu_seconds()
    table = rejection_table(outcomes, args.participants, 0.05)
    matches = paper_matches(outcomes, 0.05)
    print(markdown(table, participants=args.participants, alpha=0.05, seeds=seeds, matches=matches))
    print(
        f"{args.studies} studies of {args.participants} participants, {args.workers} workers "
        f"on {os.cpu_count()} cores: inputs {loaded - started:.1f} s, studies "
        f"{done - loaded:.1f} s ({(done - loaded) / args.studies:.1f} s per study), "
        f"total {done - started:.1f} s; CPU of the studies {cpu_done - cpu_loaded:.1f} s "
        f"(workers and this process); load average {load_before[0]:.1f} before, "
        f"{os.getloadavg()[0]:.1f} after"
    )


if __name__ == "__main__":
    main()
