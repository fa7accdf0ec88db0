"""Calibrating the simulated participants to the paper's effect sizes, over many seeds.

A 24-participant study matches a published pattern of significance only as
often as its power allows, so the simulated participants are fitted to the
paper's effect sizes instead (:mod:`study.sim.targets`): for every effect of its
Tables I and II the standardised contrast ``dz = t / sqrt(N) = sign sqrt(F / N)``
(a 1-df within effect's F is the paired t squared), and the means and SDs the
text gives (tau with and without XAI, SIPA per condition).

The fit runs on many participants at once (a pool of simulated studies, the
same seeds every time, so the numbers it compares move smoothly with a
parameter): :func:`fit_questionnaire` sets each construct group's four latent
levels so the pooled contrasts have the paper's dz (a fixed point in the
levels' contrast space, which rounding and the scale's ends bend a little)
and the SIPA grand mean, and the condition SDs so the SIPA cells have the
paper's SDs; :func:`fit_ranking` sets the judgement noise (tau without XAI),
the outline perception noise (tau with XAI) and the spread of the XAI uptake
(dz of the XAI effect on tau) by secant steps, one parameter after the other.
:func:`seed_distribution` then runs N seeds of the 24-participant study and
reports each effect's dz and F beside the paper's and how many of the 12
significance decisions match the paper's at each seed.

Every study is the server's own plan answered in-process
(:class:`study.sim.inprocess.PlannedStudy`): the answers ``xvr simulate``
gives with the same seed.

``python -m study.sim.calibrate [--write] [--no-fit] [--seeds 20] [--record FILE]
[--figure STEM]`` fits, prints the fit and the distribution over seeds
(:mod:`study.sim.seeds_report`), stores the fitted values in ``participant.yaml``
with ``--write``, the distribution in ``FILE`` and its figure in ``STEM.pdf/.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from study.protocol import Questionnaire
from study.scoring import ranking_taus, ranks_of
from study.sim.inprocess import AnsweredSession, PlannedStudy
from study.sim.participant import (
    DEFAULT_MODEL_PATH,
    ByVisualisation,
    ParticipantModel,
    load_model,
)
from study.sim.targets import (
    PAPER_N,
    PAPER_SIGNIFICANT,
    SIPA_BY_CONDITION,
    TARGETS_DZ,
    TAU_BY_XAI,
    by_effect,
)

MEASURES = ("tau", "sipa", "q7", "q8")
"""The measures of the comparison: the trial score and the questionnaire's SIPA, Q7, Q8."""

CELLS = ((False, False), (True, False), (False, True), (True, True))
"""(xai, lidar) of the four cells, in the order of :data:`CONTRASTS`' entries."""

CONTRASTS: dict[str, NDArray[np.float64]] = {
    "XAI": np.array([-1.0, 1.0, -1.0, 1.0]) / 2,
    "Lidar": np.array([-1.0, -1.0, 1.0, 1.0]) / 2,
    "XAI × Lidar": np.array([1.0, -1.0, -1.0, 1.0]) / 2,
}
"""The 1-df effects of the 2 x 2 design as contrasts of the cells (``analysis.power``'s, which a
test checks): each one's rmANOVA F is the one-sample t squared of the contrast scores."""

GROUP_OF_MEASURE = {"sipa": "perception", "q7": "trust", "q8": "plausibility"}
"""A construct of each questionnaire measure's group in ``participant.yaml``."""

POOL_SEEDS = tuple(range(1000, 1010))
"""The studies the ranking fit pools (10 x 24 participants), apart from the seeds reported."""
QUESTIONNAIRE_POOL_SEEDS = tuple(range(1000, 1060))
"""The studies the questionnaire fit pools (60 x 24: questionnaires are cheap)."""


# -- the numbers of a simulated study -------------------------------------------------------


def default_study() -> PlannedStudy:
    """The shipped protocol, scenario file and policy: plans of 24 participants, expected drives."""
    from study.server.opening import load_inputs

    return PlannedStudy.of(load_inputs("calibration"), PAPER_N)


def cells_of(
    sessions: Sequence[AnsweredSession], questionnaire: Questionnaire, *, key: str = ""
) -> pd.DataFrame:
    """Per participant x condition: mean tau of the study trials, SIPA, Q7, Q8 (scored).

    ``key`` prefixes the participant (pooled studies reuse participant labels).
    """
    sipa_items = next(s.items for s in questionnaire.scales if s.name == "SIPA")
    rows = []
    for session in sessions:
        participant = f"{key}{session.plan.participant}"
        study = [t for t in session.trials if t.trial.phase == "study"]
        taus: dict[str, list[float]] = {}
        if study:
            scores = ranking_taus(
                [ranks_of(t.answer.ranking, t.trial.object_ids) for t in study],
                [t.material.importance for t in study],
            )
            for t, tau in zip(study, scores, strict=True):
                taus.setdefault(t.trial.condition.name, []).append(float(tau))
        for planned, answers in session.questionnaires:
            condition = planned.condition
            scored = {
                item: questionnaire.scale.reverse(a) if item in questionnaire.reverse_coded else a
                for item, a in answers.items()
            }
            rows.append(
                {
                    "participant": participant,
                    "condition": condition.name,
                    "xai": condition.xai,
                    "lidar": condition.lidar,
                    "tau": float(np.nanmean(taus[condition.name]))
                    if condition.name in taus
                    else math.nan,
                    "sipa": float(np.mean([scored[i] for i in sipa_items])),
                    "q7": float(scored["Q7"]),
                    "q8": float(scored["Q8"]),
                }
            )
    return pd.DataFrame(rows)


def simulate_numbers(
    model: ParticipantModel, planned: PlannedStudy, *, seed: int = 0, trials: bool = True
) -> pd.DataFrame:
    """:func:`cells_of` one simulated study of ``planned`` at ``seed``."""
    return cells_of(
        planned.answers(model, seed=seed, trials=trials), planned.protocol.questionnaire
    )


def pooled_cells(
    model: ParticipantModel,
    planned: PlannedStudy,
    seeds: Sequence[int],
    *,
    trials: bool = True,
    executor: Executor | None = None,
) -> pd.DataFrame:
    """The cells of one study per seed, participants kept apart by seed."""
    jobs = [(model, planned, seed, trials) for seed in seeds]
    mapper: Callable[..., Any] = executor.map if executor is not None else map
    return pd.concat(list(mapper(_seed_cells, jobs)), ignore_index=True)


def _seed_cells(job: tuple[ParticipantModel, PlannedStudy, int, bool]) -> pd.DataFrame:
    model, planned, seed, trials = job
    answers = planned.answers(model, seed=seed, trials=trials)
    return cells_of(answers, planned.protocol.questionnaire, key=f"{seed}:").assign(seed=seed)


def contrast_scores(cells: pd.DataFrame, measure: str) -> dict[str, NDArray[np.float64]]:
    """Each participant's score of every contrast of ``measure`` (complete participants)."""
    wide = cells.pivot_table(index="participant", columns=["xai", "lidar"], values=measure)
    data = wide.reindex(columns=pd.MultiIndex.from_tuples(CELLS)).dropna().to_numpy(float)
    return {name: data @ c for name, c in CONTRASTS.items()}


def effect_table(cells: pd.DataFrame, measures: Sequence[str] = MEASURES) -> pd.DataFrame:
    """Per measure and effect: the contrast's mean, SD, dz, and its F and p (rmANOVA's)."""
    rows = []
    for measure in measures:
        for effect, d in contrast_scores(cells, measure).items():
            n, mean, sd = len(d), float(d.mean()), float(d.std(ddof=1))
            f = n * mean**2 / sd**2 if sd > 0 else math.inf
            rows.append(
                {
                    "measure": measure,
                    "effect": effect,
                    "n": n,
                    "mean": mean,
                    "sd": sd,
                    "dz": mean / sd if sd > 0 else math.copysign(math.inf, mean),
                    "F": f,
                    "p": float(stats.f.sf(f, 1, n - 1)),
                }
            )
    return pd.DataFrame(rows)


def cell_summary(cells: pd.DataFrame) -> dict[str, float]:
    """Tau by XAI and SIPA per condition: M and SD over participants, as the paper reports."""
    by_xai = cells.groupby(["participant", "xai"])["tau"].mean().unstack()
    summary = {}
    for level, label in ((True, "xai"), (False, "no_xai")):
        summary[f"tau_{label}"] = float(by_xai[level].mean())
        summary[f"tau_{label}_sd"] = float(by_xai[level].std())
    for condition, values in cells.groupby("condition")["sipa"]:
        summary[f"sipa_{condition}"] = float(values.mean())
        summary[f"sipa_{condition}_sd"] = float(values.std())
    return summary


# -- the fit ---------------------------------------------------------------------------------


def _with_ranking(model: ParticipantModel, **changes: Any) -> ParticipantModel:
    return dataclasses.replace(model, ranking=dataclasses.replace(model.ranking, **changes))


def _with_questionnaire(model: ParticipantModel, **changes: Any) -> ParticipantModel:
    q = dataclasses.replace(model.questionnaire, **changes)
    return dataclasses.replace(model, questionnaire=q)


def levels_of(effects: dict[str, float], grand: float) -> tuple[float, float, float, float]:
    """Latent levels (none, xai, lidar, both) with the grand mean and the 3 contrasts' means."""
    x, lidar, both = effects["XAI"], effects["Lidar"], effects["XAI × Lidar"]
    return (
        grand - (x + lidar - both) / 2,
        grand + (x - lidar - both) / 2,
        grand + (-x + lidar - both) / 2,
        grand + (x + lidar + both) / 2,
    )


def fit_questionnaire(
    model: ParticipantModel,
    planned: PlannedStudy,
    *,
    seeds: Sequence[int] = QUESTIONNAIRE_POOL_SEEDS,
    iterations: int = 6,
    executor: Executor | None = None,
) -> ParticipantModel:
    """Latent levels per construct group to the paper's dz, condition SDs to SIPA's SDs.

    Each iteration simulates the pool, then moves each group's latent contrast
    by the gap between the paper's dz times the pooled contrast SD and the
    pooled contrast mean, SIPA's grand mean to the paper's, and the variance of
    the condition offsets by the gap between the paper's and the pooled SIPA
    cell variances (None apart, the three others together).
    """
    paper_grand = float(np.mean([m for m, _ in SIPA_BY_CONDITION.values()]))
    for _ in range(iterations):
        cells = pooled_cells(model, planned, seeds, trials=False, executor=executor)
        table = effect_table(cells, ("sipa", "q7", "q8"))
        means, sds = by_effect(table, "mean"), by_effect(table, "sd")
        q = model.questionnaire
        groups = list(q.constructs)
        for measure, construct in GROUP_OF_MEASURE.items():
            index = q.group(construct)
            levels = groups[index]
            current = [levels.none, levels.xai, levels.lidar, levels.both]
            latent = {name: float(np.asarray(current) @ c) for name, c in CONTRASTS.items()}
            moved = {
                name: latent[name]
                + TARGETS_DZ[(measure, name)] * sds[(measure, name)]
                - means[(measure, name)]
                for name in CONTRASTS
            }
            grand = float(np.mean(current))
            if measure == "sipa":
                grand += paper_grand - float(cells["sipa"].mean())
            none, xai, lidar, both = (round(float(v), 3) for v in levels_of(moved, grand))
            groups[index] = dataclasses.replace(levels, none=none, xai=xai, lidar=lidar, both=both)
        sd = cells.groupby("condition")["sipa"].std()
        others = float(np.sqrt(np.mean([sd[c] ** 2 for c in ("XAI", "Lidar", "XAI+Lidar")])))
        condition_sd = q.condition_sd

        def moved_sd(current: float, simulated: float, paper: float) -> float:
            return round(float(np.sqrt(max(0.01, current**2 + paper**2 - simulated**2))), 3)

        other_sd = moved_sd(condition_sd.xai, others, SIPA_BY_CONDITION["XAI"][1])
        model = _with_questionnaire(
            model,
            constructs=tuple(groups),
            condition_sd=ByVisualisation(
                none=moved_sd(condition_sd.none, float(sd["None"]), SIPA_BY_CONDITION["None"][1]),
                xai=other_sd,
                lidar=other_sd,
                both=other_sd,
            ),
        )
    return model


@dataclass(frozen=True)
class RankingTarget:
    """One ranking parameter, the number of the pool it sets and the paper's value of it."""

    parameter: str
    measure: Callable[[pd.DataFrame], float]
    target: float
    bounds: tuple[float, float]


def _tau_mean(xai: bool) -> Callable[[pd.DataFrame], float]:
    return lambda cells: float(cells.loc[cells["xai"] == xai, "tau"].mean())


def _tau_sd(xai: bool) -> Callable[[pd.DataFrame], float]:
    def sd(cells: pd.DataFrame) -> float:
        by_participant = cells[cells["xai"] == xai].groupby("participant")["tau"].mean()
        return float(by_participant.std())

    return sd


def _xai_dz(cells: pd.DataFrame) -> float:
    d = contrast_scores(cells, "tau")["XAI"]
    return float(d.mean() / d.std(ddof=1))


RANKING_TARGETS = (
    RankingTarget("decision_sd", _tau_mean(False), TAU_BY_XAI[False][0], (0.05, 5.0)),
    RankingTarget("xai_perception_sd", _tau_mean(True), TAU_BY_XAI[True][0], (0.0, 3.0)),
    RankingTarget("xai_uptake_sd", _xai_dz, TARGETS_DZ[("tau", "XAI")], (0.0, 4.0)),
    RankingTarget("skill_sd", _tau_sd(False), TAU_BY_XAI[False][1], (0.0, 2.0)),
)
"""What :func:`fit_ranking` fits, in order: tau without XAI, tau with XAI, the XAI effect's dz,
the SD of tau without XAI between participants."""


def secant(
    function: Callable[[float], float],
    target: float,
    start: float,
    bounds: tuple[float, float],
    *,
    steps: int = 4,
    tolerance: float = 0.005,
) -> float:
    """Where ``function`` meets ``target``, by secant steps from ``start`` kept inside ``bounds``.

    A first step of 20 % finds the slope; a flat slope (a step that changed
    nothing) stops at the better of the two points.
    """
    low, high = bounds
    x0, f0 = start, function(start) - target
    if abs(f0) <= tolerance:
        return x0
    x1 = min(high, max(low, x0 * 1.2 if x0 > 0 else 0.1 * (high - low)))
    for _ in range(steps):
        f1 = function(x1) - target
        if abs(f1) <= tolerance or f1 == f0:
            return x1 if abs(f1) < abs(f0) else x0
        x0, x1, f0 = x1, min(high, max(low, x1 - f1 * (x1 - x0) / (f1 - f0))), f1
    return x1


def fit_ranking(
    model: ParticipantModel,
    planned: PlannedStudy,
    *,
    seeds: Sequence[int] = POOL_SEEDS,
    rounds: int = 2,
    executor: Executor | None = None,
    log: Callable[[str], None] = print,
) -> ParticipantModel:
    """The :data:`RANKING_TARGETS` parameters, one after the other, ``rounds`` times over."""
    for _ in range(rounds):
        for goal in RANKING_TARGETS:

            def measured(
                value: float, goal: RankingTarget = goal, model: ParticipantModel = model
            ) -> float:
                changed = _with_ranking(model, **{goal.parameter: value})
                cells = pooled_cells(changed, planned, seeds, executor=executor)
                result = goal.measure(cells)
                log(f"  {goal.parameter} = {value:.3f} -> {result:.3f}")
                return result

            start = float(getattr(model.ranking, goal.parameter))
            value = secant(measured, goal.target, start, goal.bounds)
            model = _with_ranking(model, **{goal.parameter: round(value, 3)})
    return model


# -- the distribution over seeds -------------------------------------------------------------


def seed_distribution(cells: pd.DataFrame) -> pd.DataFrame:
    """Per seed of :func:`pooled_cells` and effect: dz, F, p and whether it matches the paper's
    significance decision (alpha = .05)."""
    frames = []
    for seed, study in cells.groupby("seed", sort=True):
        table = effect_table(study).assign(seed=seed)
        significant = table["p"] < 0.05
        paper = [
            PAPER_SIGNIFICANT[(m, e)]
            for m, e in zip(table["measure"], table["effect"], strict=True)
        ]
        frames.append(table.assign(matches=significant == np.asarray(paper)))
    return pd.concat(frames, ignore_index=True)


# -- the model file --------------------------------------------------------------------------


def write_ranking_values(path: Path, values: dict[str, float]) -> None:
    """Replace ``key: number`` lines in the model YAML, keeping its comments."""
    text = path.read_text(encoding="utf-8")
    for key, value in values.items():
        text, count = re.subn(
            rf"^(\s*{key}:\s*)[-0-9.eE]+", rf"\g<1>{value}", text, count=1, flags=re.M
        )
        if count != 1:
            raise KeyError(f"{path} has no line '{key}: <number>'")
    path.write_text(text, encoding="utf-8")


def write_questionnaire_values(path: Path, model: ParticipantModel) -> None:
    """Replace the questionnaire's construct levels and condition SDs, keeping the comments."""
    text = path.read_text(encoding="utf-8")
    q = model.questionnaire

    def levels(values: ByVisualisation) -> str:
        return ", ".join(f"{v}: {values.of(v):g}" for v in ("none", "xai", "lidar", "both"))

    replacements = [
        (rf"(names: \[{', '.join(group.names)}\], )[^}}]*", rf"\g<1>{levels(group)}")
        for group in q.constructs
    ]
    replacements.append((r"(condition_sd: \{)[^}]*", rf"\g<1>{levels(q.condition_sd)}"))
    for pattern, replacement in replacements:
        text, count = re.subn(pattern, replacement, text, count=1)
        if count != 1:
            raise KeyError(f"{path} has no line matching {pattern!r}")
    path.write_text(text, encoding="utf-8")


def write_model(path: Path, model: ParticipantModel) -> None:
    """Store every value the fit sets in the model file."""
    write_ranking_values(
        path, {goal.parameter: getattr(model.ranking, goal.parameter) for goal in RANKING_TARGETS}
    )
    write_questionnaire_values(path, model)


def main(argv: Sequence[str] | None = None) -> int:
    import concurrent.futures
    import os

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL_PATH)
    parser.add_argument("--write", action="store_true", help="store the fit in the model file")
    parser.add_argument("--no-fit", action="store_true", help="only the distribution over seeds")
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0..N-1 reported (20)")
    parser.add_argument("--record", type=Path, help="write the distribution (markdown) here")
    parser.add_argument("--figure", type=Path, help="draw the dz over seeds to FILE.pdf/.png")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    planned = default_study()
    model = load_model(args.model)
    with concurrent.futures.ProcessPoolExecutor(args.workers) as executor:
        if not args.no_fit:
            model = fit_questionnaire(model, planned, executor=executor)
            model = fit_ranking(model, planned, executor=executor)
            r = model.ranking
            print(
                "fitted:",
                ", ".join(f"{g.parameter}={getattr(r, g.parameter)}" for g in RANKING_TARGETS),
            )
            for group in model.questionnaire.constructs:
                print(f"  {'/'.join(group.names)}: {group}")
            print(f"  condition_sd: {model.questionnaire.condition_sd}")
        pool = pooled_cells(model, planned, POOL_SEEDS, executor=executor)
        summary = cell_summary(pool)
        print("fit pool:", ", ".join(f"{k}={v:.2f}" for k, v in summary.items()))
        reported = pooled_cells(model, planned, range(args.seeds), executor=executor)
    from study.sim.seeds_report import distribution_markdown, seed_figure

    distribution = seed_distribution(reported)
    summary = cell_summary(reported)
    print(f"seeds 0-{args.seeds - 1}:", ", ".join(f"{k}={v:.2f}" for k, v in summary.items()))
    text = distribution_markdown(distribution, effect_table(reported))
    print(text)
    if args.record:
        args.record.write_text(text, encoding="utf-8")
    if args.figure:
        seed_figure(distribution, effect_table(reported), args.figure)
    if args.write:
        write_model(args.model, model)
        print(f"written to {args.model}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
