"""A whole simulated study: the real server in-process and N virtual headsets over loopback.

:func:`simulate_study` starts :func:`study.server.launch.start_study_server`
for participants 1..N, runs one :func:`~study.sim.link.run_headset` per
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

from study.participants import participant_label
from study.recording.errors import ParticipantExistsError
from study.recording.reader import read_table
from study.recording.schema import read_session
from study.sansio.plan import PlannedQuestionnaire, SessionPlan
from study.sim.errors import SimulationError
from study.sim.headset import HeadsetCore, HeadsetStats
from study.sim.link import HeadsetOptions, run_headset
from study.sim.participant import DEFAULT_MODEL_PATH, SimulatedParticipant, load_model

SCRIPTED_CONSENT_NOTE = "simulated participant: consent confirmed by xvr simulate"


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
    clock_speed: float | None = None
    """The server's clock speed (``xvr serve --clock-speed``); None: the inputs' (1.0 for
    the shipped files): the virtual headsets wait out the hold, ``hold_s / clock_speed``."""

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


@dataclass(frozen=True)
class FleetSpec:
    """The virtual headsets one worker runs (picklable, for a worker process)."""

    url: str
    token: str
    participants: tuple[int, ...]
    protocol_path: Path
    seed: int = 0
    speed: float = math.inf
    drop_rate: float = 0.0
    model_path: Path | None = None
    max_reconnect_s: float = 60.0


async def run_fleet(spec: FleetSpec) -> list[HeadsetStats]:
    """One virtual headset per participant of ``spec``, concurrently, until every session ends."""
    from study.protocol import load_protocol

    protocol = load_protocol(spec.protocol_path)
    model = load_model(spec.model_path or DEFAULT_MODEL_PATH)
    runs = []
    for p in spec.participants:
        person = SimulatedParticipant.create(model, seed=spec.seed, number=p)
        options = HeadsetOptions(
            url=spec.url,
            token=spec.token,
            participant_id=participant_label(p),
            speed=spec.speed,
            drop_rate=spec.drop_rate,
            drop_seed=spec.seed * 100_003 + p,
            max_reconnect_s=spec.max_reconnect_s,
        )
        runs.append(run_headset(HeadsetCore(person, protocol=protocol), options))
    return list(await asyncio.gather(*runs))


def run_fleet_in_process(spec: FleetSpec) -> list[HeadsetStats]:
    """:func:`run_fleet` in its own event loop (the entry point of a worker process)."""
    return asyncio.run(run_fleet(spec))


async def simulate_async(
    settings: SimulationSettings,
    *,
    inputs: Any = None,
    progress: bool = False,
    workers: int = 1,
) -> SimulationReport:
    """Run the study; ``inputs`` (:class:`study.server.launch.StudyInputs`) skips loading files.

    The server runs on this event loop; the virtual headsets run in
    ``workers`` worker processes (so server and headsets use separate cores),
    or on this loop too with ``workers=0``.
    """
    from study.protocol import DEFAULT_PROTOCOL_PATH
    from study.server.launch import confirm_consent, start_study_server

    settings.check()
    numbers = list(range(1, settings.participants + 1))
    started = time.perf_counter()
    protocol_path = settings.protocol or DEFAULT_PROTOCOL_PATH
    try:
        server = await start_study_server(
            settings.study,
            numbers,
            data_dir=settings.out.parent,
            protocol_path=protocol_path,
            scenarios_path=settings.scenarios,
            policy_dir=settings.policy,
            inputs=inputs,
            clock_speed=settings.clock_speed,
        )
    except ParticipantExistsError as exc:
        raise SimulationError(
            f"{exc.folder} already holds data; a simulated study starts "
            f"fresh and never overwrites: pass another --out or move {settings.out} away"
        ) from exc
    try:
        await confirm_consent(server, SCRIPTED_CONSENT_NOTE)
        plans = {r.participant: r.session.ctx.plan for r in server.runtimes}
        source = inputs.protocol.source if inputs is not None else str(protocol_path)
        specs = [
            FleetSpec(
                url=server.url,
                token=server.token,
                participants=tuple(numbers[k :: max(workers, 1)]),
                protocol_path=Path(source),
                seed=settings.seed,
                speed=settings.speed,
                drop_rate=settings.drop_rate,
                model_path=settings.model,
            )
            for k in range(min(max(workers, 1), len(numbers)))
        ]
        fleets = asyncio.gather(*(_start_fleet(spec, in_process=workers == 0) for spec in specs))
        if progress:
            await _show_progress(server, fleets, sum(len(p.trials) for p in plans.values()))
        stats = [s for fleet in await fleets for s in fleet]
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
    stats.sort(key=lambda h: h.number)
    return SimulationReport(settings.out, elapsed, stats, problems)


async def _start_fleet(spec: FleetSpec, *, in_process: bool) -> list[HeadsetStats]:
    if in_process:
        return await run_fleet(spec)
    import concurrent.futures
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=context) as pool:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(pool, run_fleet_in_process, spec)


async def _show_progress(server: Any, fleets: asyncio.Future[Any], total: int) -> None:
    """A tqdm bar of the trials the server has recorded, until the fleets end."""
    from tqdm import tqdm

    with tqdm(total=total, unit="trial", desc="simulated trials") as bar:
        while not fleets.done():
            await asyncio.wait([fleets], timeout=0.25)
            bar.update(sum(r.completed_trials for r in server.runtimes) - bar.n)


def simulate_study(
    settings: SimulationSettings, *, progress: bool = False, workers: int = 1
) -> SimulationReport:
    """:func:`simulate_async` in a fresh event loop."""
    return asyncio.run(simulate_async(settings, progress=progress, workers=workers))
