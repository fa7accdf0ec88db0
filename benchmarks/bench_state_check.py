"""What the protocol 1.3.0 checks add to the server's handling of one ``state``.

The server now integrates the kinematics and casts the lidar at the reported
pose for every state (``study.sansio.consistency``), and fingerprints every
event to tell a resend from another event under the same seq. This measures,
on states a correct headset sends in real drives (the scripted headset of the
server tests, through the real codec and session):

- the added cost: ``pose_problem`` + ``lidar_problem`` + ``fingerprint`` per state;
- the whole sans-I/O transition of a state (decode excluded), with the checks.

Run::

    PYTHONPATH=. nice -n 10 .venv/bin/python benchmarks/bench_state_check.py [--states 600]

Results (machine, load, median, p99) go to ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import time
from unittest import mock

import numpy as np

from study.nav.geometry import NO_HIT
from study.nav.world import World
from study.sansio.codec import Codec, StateReport
from study.sansio.consistency import lidar_problem, pose_problem
from study.sansio.session import Phase, Session, fingerprint
from tests.server.helpers import ScriptedHeadset, context


def collect_states(n_states: int) -> list[tuple[Session, StateReport]]:
    """``n_states`` states of real drives, each with the session just before it arrives.

    The loop of ``tests.server.helpers.play``, keeping a session per state.
    """
    codec = Codec(rays=360, range_m=6.0)
    ctx = context(trials_per_block=12)
    session = Session(ctx)
    session.start(0.0)
    headset = ScriptedHeadset()
    samples: list[tuple[Session, StateReport]] = []
    outbox = [json.dumps({"type": "ready"})]
    t = 0.0
    while outbox and len(samples) < n_states:
        frame = outbox.pop(0)
        t += 0.05
        message = codec.decode(frame)
        if isinstance(message, StateReport) and session.state.phase is Phase.DRIVING:
            snapshot = Session(ctx, session.state)
            samples.append((snapshot, message))
        result = session.receive(message, t)
        for reply in result.wire_messages:
            t += headset.wait_before(reply)
            outbox.extend(headset.respond(reply))
    return samples


def quantiles(values_s: list[float]) -> tuple[float, float]:
    values = sorted(v * 1e6 for v in values_s)
    return statistics.median(values), values[min(len(values) - 1, int(0.99 * len(values)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=600)
    args = parser.parse_args()
    samples = collect_states(args.states)
    added, with_checks, without_checks = [], [], []
    worlds: dict[str, World] = {}
    unchecked = {  # where the session looks each check up
        "study.sansio.session.headset": {
            "pose_problem": lambda expected, reported: None,
            "lidar_problem": lambda world, pose, distances, hits: None,
        },
        "study.sansio.session.machine": {"fingerprint": lambda message: b""},
    }
    for session, state in samples:
        progress = session.state.trial
        assert progress is not None
        scene = session.ctx.plan.items[session.state.item].scenario.scene  # type: ignore[union-attr]
        world = worlds.setdefault(scene.id, World(scene, session.ctx.settings))
        ids = {o: i for i, o in enumerate(scene.obstacle_ids)}
        hits = np.array([NO_HIT if h is None else ids[h] for h in state.hit_ids], dtype=np.int64)
        started = time.perf_counter()
        assert pose_problem(progress.pose, state.pose) is None
        assert lidar_problem(world, state.pose, state.distances, hits) is None
        fingerprint(state)
        added.append(time.perf_counter() - started)
        # the same state's whole transition with and without the checks, back to back
        before = session.state
        started = time.perf_counter()
        result = session.receive(state, 100.0)
        with_checks.append(time.perf_counter() - started)
        assert result.messages[0].TYPE == "step", result.messages[0]
        session.state = before
        with contextlib.ExitStack() as patches:
            for module, stand_ins in unchecked.items():
                patches.enter_context(mock.patch.multiple(module, **stand_ins))  # type: ignore[arg-type]
            started = time.perf_counter()
            session.receive(state, 100.0)
            without_checks.append(time.perf_counter() - started)
    load = os.getloadavg()
    machine = platform.processor() or platform.machine()
    print(f"{machine}, {os.cpu_count()} cores, load average {load[0]:.1f} {load[1]:.1f} "
          f"{load[2]:.1f}; {len(samples)} states")  # fmt: skip
    for name, values in (
        ("added checks (pose + lidar + fingerprint)", added),
        ("state transition with the checks", with_checks),
        ("state transition without them", without_checks),
    ):
        median, p99 = quantiles(values)
        print(f"{name}: median {median:.0f} us, p99 {p99:.0f} us")


if __name__ == "__main__":
    main()
