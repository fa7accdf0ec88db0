"""``xvr power --simulate N``: N whole simulated studies through the real analysis, on every core.

Study ``k`` (0 .. N-1) is the in-process study of seed ``--seed + k``
(:mod:`study.sim.inprocess`: the server's plans answered by the simulated
participants, the answers ``xvr simulate --seed`` gives) read by
:func:`analysis.pipeline.analyse` as a recorded study, under the default
exclusion policy. Per effect of every rmANOVA (tau, SIPA, Q7, Q8) it reports
the share of studies with p < alpha and its Wilson interval, beside the
analytic power of the same effect at the simulated population's effect sizes
(every study's analysed participants pooled, :meth:`EffectSizes.from_cells`)
and at the paper's (dz = sqrt(F / 24) of its Tables I and II). The studies
run in a process pool (``--workers``, default one per core), each worker
loading the inputs once.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from analysis.apa import number
from study import data_root

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from study.sim.inprocess import PlannedStudy
    from study.sim.participant import ParticipantModel

PAPER_N = 24
"""The paper's participants: its F(1, 23) give dz = sqrt(F / 24)."""

SINGLE_THREADED = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Set to 1 for the workers: each study is small, and two workers that each start a BLAS
thread per core only wait for each other."""


@dataclass(frozen=True)
class StudyOutcome:
    """One analysed simulated study: every effect's F and p, and the analysed cells."""

    seed: int
    effects: pd.DataFrame
    """measure, effect, F, p (one row per effect of each rmANOVA)."""
    cells: pd.DataFrame
    """participant (``seed:P001``), xai, lidar and one column per measure."""


_WORKER: dict[str, Any] = {}


def _start_worker(planned: PlannedStudy, model: ParticipantModel) -> None:
    _WORKER.update(planned=planned, model=model)


def analysed_study(seed: int) -> StudyOutcome:
    """Simulate the worker's planned study at ``seed`` and run the whole analysis on it."""
    return analyse_simulated(_WORKER["planned"], _WORKER["model"], seed)


def analyse_simulated(planned: PlannedStudy, model: ParticipantModel, seed: int) -> StudyOutcome:
    """The in-process study of ``seed`` through :func:`analysis.pipeline.analyse`."""
    from analysis.exclusions import ExclusionPolicy
    from analysis.loading import StudyData
    from analysis.pipeline import analyse
    from study.sim.inprocess import simulate_in_process

    study = simulate_in_process(planned, model, seed=seed)
    data = StudyData(
        folder=Path(study.study),
        sessions=pd.DataFrame(list(study.sessions)),
        steps=None,
        **{name: table.to_pandas() for name, table in study.tables.items()},
    )
    results = analyse(data, planned.protocol, ExclusionPolicy())
    anovas = [results.ranking_anova, *results.questionnaire_anovas]
    effects = pd.concat(
        [a.table[["effect", "F", "p"]].assign(measure=a.dv) for a in anovas if a.ran],
        ignore_index=True,
    )
    keys = ["participant", "xai", "lidar"]
    cells = results.ranking_cells[[*keys, "tau"]].merge(
        results.questionnaire_cells[[*keys, *(a.dv for a in results.questionnaire_anovas)]],
        on=keys,
        how="outer",
    )
    cells["participant"] = f"{seed}:" + cells["participant"].astype(str)
    return StudyOutcome(seed, effects[["measure", "effect", "F", "p"]], cells)


def simulate_studies(
    planned: PlannedStudy,
    model: ParticipantModel,
    seeds: Sequence[int],
    *,
    workers: int,
    progress: bool = True,
) -> list[StudyOutcome]:
    """Every seed's analysed study, in a pool of ``workers`` processes (0: in this one)."""
    from tqdm import tqdm

    bar = tqdm(total=len(seeds), unit="study", desc="simulated studies", disable=not progress)
    if workers == 0:
        outcomes = []
        for seed in seeds:
            outcomes.append(analyse_simulated(planned, model, seed))
            bar.update()
        bar.close()
        return outcomes
    import concurrent.futures
    import multiprocessing

    saved = {name: os.environ.get(name) for name in SINGLE_THREADED}
    os.environ.update(dict.fromkeys(SINGLE_THREADED, "1"))
    try:
        with concurrent.futures.ProcessPoolExecutor(
            workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
            initargs=(planned, model),
        ) as pool:
            futures = [pool.submit(analysed_study, seed) for seed in seeds]
            for _ in concurrent.futures.as_completed(futures):
                bar.update()
            outcomes = [f.result() for f in futures]
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        bar.close()
    return outcomes


def rejection_table(
    outcomes: Sequence[StudyOutcome], participants: int, alpha: float
) -> pd.DataFrame:
    """Per measure and effect: studies, significant, rate, Wilson interval, analytic powers.

    ``power_simulated``: the analytic power at N = ``participants`` of the effect
    sizes of all studies' participants pooled; ``power_paper``: at the paper's dz.
    """
    from analysis.power import EffectSizes, analytic_power, contrast_power, wilson_interval
    from study.sim.targets import TARGETS_DZ

    effects = pd.concat([o.effects for o in outcomes], ignore_index=True)
    cells = pd.concat([o.cells for o in outcomes], ignore_index=True)
    rows = []
    for (measure, effect), group in effects.groupby(["measure", "effect"], sort=False):
        significant = int((group["p"] < alpha).sum())
        low, high = wilson_interval(significant, len(group))
        pooled = EffectSizes.from_cells(cells, str(measure), f"{measure}, simulated, pooled")
        power = analytic_power(pooled, [participants], alpha)
        at_n = power[power["effect"] == effect].iloc[0]
        paper_dz = TARGETS_DZ.get((str(measure).lower(), str(effect)))
        rows.append(
            {
                "measure": measure,
                "effect": effect,
                "studies": len(group),
                "significant": significant,
                "rate": significant / len(group),
                "wilson_low": low,
                "wilson_high": high,
                "dz_simulated": float(at_n["dz"]),
                "power_simulated": float(at_n["power"]),
                "dz_paper": paper_dz,
                "power_paper": None
                if paper_dz is None
                else contrast_power(paper_dz, participants, alpha),
            }
        )
    return pd.DataFrame(rows)


def paper_matches(outcomes: Sequence[StudyOutcome], alpha: float) -> list[int]:
    """Per study: of the paper's 12 effects, how many it decides as the paper did at ``alpha``."""
    from scipy import stats

    from analysis.published import PUBLISHED_F

    critical = float(stats.f.isf(alpha, 1, PAPER_N - 1))
    counts = []
    for outcome in outcomes:
        rows = outcome.effects[["measure", "effect", "p"]].itertuples(index=False)
        p = {(str(m), str(e)): float(v) for m, e, v in rows}
        counts.append(
            sum((p[key] < alpha) == (f > critical) for key, f in PUBLISHED_F.items() if key in p)
        )
    return counts


def expected_matches(participants: int, alpha: float) -> float:
    """The matches of 12 a study of ``participants`` makes on average if the true effects are
    the paper's (dz = sqrt(F / 24)): each effect's power where the paper found it significant,
    one minus it where it did not."""
    from scipy import stats

    from analysis.power import contrast_power
    from analysis.published import PUBLISHED_F

    critical = float(stats.f.isf(alpha, 1, PAPER_N - 1))
    total = 0.0
    for f in PUBLISHED_F.values():
        power = contrast_power(math.sqrt(f / PAPER_N), participants, alpha)
        total += power if f > critical else 1 - power
    return total


def markdown(
    table: pd.DataFrame,
    *,
    participants: int,
    alpha: float,
    seeds: range,
    matches: Sequence[int] = (),
) -> str:
    """The rejection table as markdown, with what was run (``matches``: :func:`paper_matches`)."""
    lines = [
        f"# Power by simulation: {seeds.stop - seeds.start} studies of {participants} "
        f"simulated participants (seeds {seeds.start}-{seeds.stop - 1}), alpha = {alpha}",
        "",
        "Each study went through the whole analysis (`xvr analyze`'s rmANOVAs). Rate: share "
        "of studies with p < alpha, with its Wilson 95% interval; analytic: the noncentral-t "
        "power at N = "
        f"{participants} of the simulated participants' effect sizes (all studies pooled) "
        "and of the paper's (dz = sqrt(F / 24)).",
        "",
        "| measure | effect | significant | rate (95% CI) | analytic, simulated dz | "
        "analytic, paper dz |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for row in table.itertuples():
        paper = (
            "-"
            if pd.isna(row.power_paper)
            else f"{_share(row.power_paper)} (dz {row.dz_paper:.2f})"
        )
        lines.append(
            f"| {row.measure} | {row.effect} | {row.significant} of {row.studies} | "
            f"{_share(row.rate)} ({_share(row.wilson_low)}-{_share(row.wilson_high)}) | "
            f"{_share(row.power_simulated)} (dz {row.dz_simulated:.2f}) | {paper} |"
        )
    if matches:
        lines += [
            "",
            f"Of the paper's 12 significance decisions, a study matched median "
            f"{statistics.median(matches):g} (range {min(matches)}-{max(matches)}); a study of "
            f"{participants} whose true effects were the paper's would match "
            f"{expected_matches(participants, alpha):.1f} on average.",
        ]
    return "\n".join(lines) + "\n"


def _share(value: Any) -> str:
    """A rate or power as APA prints a value that cannot exceed 1: ``.85``."""
    return number(float(value), 2, bounded=True)


def rate_figure(table: pd.DataFrame, *, studies: int, participants: int) -> Figure:
    """Per effect: the simulated rate with its Wilson interval beside both analytic powers."""
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7.0, 3.4), constrained_layout=True)
    x = np.arange(len(table))
    ax.errorbar(
        x,
        table["rate"],
        yerr=[table["rate"] - table["wilson_low"], table["wilson_high"] - table["rate"]],
        fmt="o",
        color="black",
        capsize=3,
        label=f"significant in {studies} simulated studies (Wilson 95% CI)",
    )
    ax.plot(x - 0.2, table["power_simulated"], "o", mfc="none", color="tab:blue",
            label="analytic power, simulated participants' dz")  # fmt: skip
    ax.plot(x + 0.2, table["power_paper"].astype(float), "x", color="tab:red",
            label="analytic power, the paper's dz")  # fmt: skip
    ax.set_xticks(x, [f"{m}\n{e}" for m, e in zip(table["measure"], table["effect"], strict=True)],
                  fontsize=7)  # fmt: skip
    for boundary in range(3, len(table), 3):
        ax.axvline(boundary - 0.5, color="0.85", lw=0.8)
    ax.set_ylim(0, 1.02)
    ax.set_ylabel(f"power at N = {participants}")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.25), ncol=2, frameon=False)
    return fig


def run_simulated(args: argparse.Namespace) -> int:
    """``xvr power --simulate N``."""
    from analysis.errors import AnalysisError
    from study.server.opening import load_inputs
    from study.sim.inprocess import PlannedStudy
    from study.sim.participant import load_model

    if args.simulate < 1 or args.participants < 2:
        raise AnalysisError(
            f"--simulate {args.simulate} --participants {args.participants}: need at least 1 "
            "study of at least 2 participants"
        )
    if args.data_dir is not None or args.means is not None:
        raise AnalysisError("--simulate makes its own studies: give no DATA_DIR or --means")
    if args.workers is not None and args.workers < 0:
        raise AnalysisError(
            f"--workers {args.workers}: give a number of worker processes, 0 to run the studies "
            "in this process, or leave it out for one per core"
        )
    workers = args.workers if args.workers is not None else os.cpu_count() or 1
    planned = PlannedStudy.of(load_inputs("power-simulation"), args.participants)
    model = load_model()
    seeds = range(args.seed, args.seed + args.simulate)
    outcomes = simulate_studies(
        planned, model, list(seeds), workers=min(workers, len(seeds)), progress=not args.quiet
    )
    table = rejection_table(outcomes, args.participants, args.alpha)
    out = args.out or data_root.reports() / "power"
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "power_simulated.csv", index=False)
    text = markdown(
        table,
        participants=args.participants,
        alpha=args.alpha,
        seeds=seeds,
        matches=paper_matches(outcomes, args.alpha),
    )
    (out / "power_simulated.md").write_text(text, encoding="utf-8")
    from analysis.figures import save_figure
    from analysis.provenance import SIMULATED_MARK

    figure = rate_figure(table, studies=len(seeds), participants=args.participants)
    save_figure(figure, out / "power_simulated", mark=SIMULATED_MARK)
    print(text.split("\n", 2)[2], end="")
    print(f"table -> {out / 'power_simulated.csv'}; figure -> {out / 'power_simulated.pdf'}")
    return 0
