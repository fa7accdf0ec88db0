"""A whole simulated study: the real server in-process and N virtual headsets over loopback.

:func:`simulate_study` starts :func:`study.server.launch.start_study_server`
for participants 1..N, runs one :func:`~study.sim.headset.run_headset` per
participant concurrently on the same event loop (real sockets, real protocol,
real recorder), waits until every session is done and then checks the
recorded dataset against each participant's plan (:func:`dataset_problems`).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from study.recording.reader import read_table
from study.recording.schema import read_session
from study.server.plan import PlannedQuestionnaire, SessionPlan, participant_label
from study.sim.errors import SimulationError
from study.sim.headset import HeadsetCore, HeadsetOptions, HeadsetStats, run_headset
from study.sim.participant import DEFAULT_MODEL_PATH, SimulatedParticipant, load_model


@dataclass(frozen=True)
class SimulationSettings:
    """What ``xvr simulate`` runs; ``out`` is the study's folder (``data/raw/<study>``)."""

    study: str
    participants: int
    out: Path
    protocol: Path | None = None
    scenarios: Path | None = None
    policy: Path | None = None
    speed: float = math.inf
    seed: int = 0
    model: Path | None = None
    drop_rate: float = 0.0

    def check(self) -> None:
        if self.participants < 1:
            raise SimulationError("--participants must be at least 1")
        if self.out.name != self.study:
            raise SimulationError(
                f"--out {self.out} must end in the study's name ({self.study}): the data format "
                f"keeps each study in a folder named after it, e.g. data/raw/{self.study}"
            )
        if not self.speed > 0:
            raise SimulationError("--speed must be positive ('inf' for no waiting)")
        if not 0 <= self.drop_rate < 1:
            raise SimulationError("the drop rate must be in [0, 1)")


@dataclass
class SimulationReport:
    """How a simulated study went."""

    out: Path
    elapsed_s: float
    headsets: list[HeadsetStats]
    problems: dict[str, list[str]] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Every session done, every planned record present exactly once, no server error."""
        return not any(self.problems.values()) and all(
            h.finished == "done" and not h.errors for h in self.headsets
        )

    def summary(self) -> str:
        rankings = sum(h.trials_ranked for h in self.headsets)
        drops = sum(h.drops for h in self.headsets)
        errors = sum(len(h.errors) for h in self.headsets)
        latencies = sorted(t for h in self.headsets for t in h.latencies_s)
        p50 = latencies[len(latencies) // 2] * 1e3 if latencies else math.nan
        lines = [
            f"simulated {len(self.headsets)} participants in {self.elapsed_s:.1f} s -> {self.out}",
            f"  {rankings} rankings, {drops} dropped connections, {errors} server errors, "
            f"heartbeat round trip median {p50:.1f} ms",
        ]
        for participant, problems in self.problems.items():
            lines += [f"  {participant}: {problem}" for problem in problems]
        lines.append("  dataset complete" if self.complete else "  dataset INCOMPLETE")
        return "\n".join(lines)


def dataset_problems(folder: Path, plan: SessionPlan) -> list[str]:
    """How a participant's recorded folder falls short of its plan (empty: complete).

    Complete means: session.json says completed; every planned trial has
    exactly one final (completed or skipped) attempt and no attempt twice;
    every block's questionnaire, the demographics and the freeform answers
    are there.
    """
    if not (folder / "session.json").is_file():
        return [f"{folder} has no session.json"]
    problems = []
    status = read_session(folder)["status"]
    if status != "completed":
        problems.append(f"session status is {status}")
    trials = read_table(folder, "trials").to_pylist()
    attempts = Counter((t["phase"], t["trial_index"], t["attempt"]) for t in trials)
    problems += [f"attempt {key} recorded {n} times" for key, n in attempts.items() if n > 1]
    final = Counter(
        (t["phase"], t["trial_index"]) for t in trials if t["status"] in ("completed", "skipped")
    )
    for trial in plan.trials:
        count = final[(trial.phase, trial.trial_index)]
        if count != 1:
            problems.append(f"trial {trial.trial_id} has {count} final attempts, expected 1")
    blocks = sorted(set(read_table(folder, "questionnaire").column("block").to_pylist()))
    planned = sorted(i.block for i in plan.items if isinstance(i, PlannedQuestionnaire))
    if blocks != planned:
        problems.append(f"questionnaires of blocks {blocks}, expected {planned}")
    for form in ("demographics", "freeform"):
        if read_table(folder, form).num_rows == 0:
            problems.append(f"no {form} answers")
    return problems


async def run_headsets(
    url: str,
    token: str,
    participants: list[int],
    *,
    protocol: Any,
    seed: int = 0,
    speed: float = math.inf,
    drop_rate: float = 0.0,
    model_path: Path | None = None,
    max_reconnect_s: float = 60.0,
    progress: bool = False,
    total_trials: int | None = None,
) -> list[HeadsetStats]:
    """One virtual headset per participant, concurrently, until every session ends."""
    model = load_model(model_path or DEFAULT_MODEL_PATH)
    cores = [
        HeadsetCore(SimulatedParticipant.create(model, seed=seed, participant=p), protocol=protocol)
        for p in participants
    ]
    tasks = [
        asyncio.create_task(
            run_headset(
                core,
                HeadsetOptions(
                    url=url,
                    token=token,
                    participant_id=participant_label(p),
                    speed=speed,
                    drop_rate=drop_rate,
                    drop_seed=seed * 100_003 + p,
                    max_reconnect_s=max_reconnect_s,
                ),
            )
        )
        for core, p in zip(cores, participants, strict=True)
    ]
    if progress:
        from tqdm import tqdm

        with tqdm(total=total_trials, unit="trial", desc="simulated trials") as bar:
            while not all(t.done() for t in tasks):
                await asyncio.sleep(0.25)
                bar.update(sum(c.stats.trials_ranked for c in cores) - bar.n)
    return list(await asyncio.gather(*tasks))


async def simulate_async(
    settings: SimulationSettings, *, inputs: Any = None, progress: bool = False
) -> SimulationReport:
    """Run the study; ``inputs`` (:class:`study.server.launch.StudyInputs`) skips loading files."""
    from study.protocol import DEFAULT_PROTOCOL_PATH
    from study.server.launch import start_study_server

    settings.check()
    numbers = list(range(1, settings.participants + 1))
    started = time.perf_counter()
    server = await start_study_server(
        settings.study,
        numbers,
        data_dir=settings.out.parent,
        protocol_path=settings.protocol or DEFAULT_PROTOCOL_PATH,
        scenarios_path=settings.scenarios,
        policy_dir=settings.policy,
        inputs=inputs,
    )
    try:
        plans = {r.participant: r.session.ctx.plan for r in server.runtimes}
        protocol = server.runtimes[0].session.ctx.protocol
        stats = await run_headsets(
            server.url,
            server.token,
            numbers,
            protocol=protocol,
            seed=settings.seed,
            speed=settings.speed,
            drop_rate=settings.drop_rate,
            model_path=settings.model,
            progress=progress,
            total_trials=sum(len(p.trials) for p in plans.values()),
        )
        await asyncio.wait_for(server.wait_done(), timeout=30)
    finally:
        await server.stop()
        for runtime in server.runtimes:
            if runtime.recorder is not None and runtime.finished is None:
                runtime.recorder.close()
    elapsed = time.perf_counter() - started
    problems = {
        label: dataset_problems(settings.out / label, plan) for label, plan in plans.items()
    }
    return SimulationReport(settings.out, elapsed, stats, problems)


def simulate_study(settings: SimulationSettings, *, progress: bool = False) -> SimulationReport:
    """:func:`simulate_async` in a fresh event loop."""
    return asyncio.run(simulate_async(settings, progress=progress))
