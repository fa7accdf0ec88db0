"""Do participants beat the nearness strategies? Each condition's tau beside theirs, same trials.

A participant who ignores the display can still rank the objects by how near
they are to the robot's drive or to the robot where it halts
(:mod:`study.design.heuristic`). For every analysed trial this scores both
strategies against the trial's recorded ground truth with the trial's own
score (:func:`study.scoring.ranking_taus`), so the strategies and the
participants are compared on exactly the same trials. The scenes come from
the scenario set each session recorded by hash (:mod:`study.design.archive`);
trials whose set is not at hand are left out of the table, and a note says so.

The table has one row per condition: participants and trials, the mean tau
of the participants and of each strategy (means of per-participant means,
as the ANOVA's cells), and per strategy the mean paired difference
participant minus strategy with its 95 % t interval over participants and
how many participants beat it (a higher mean tau over the condition's trials).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import pandas as pd
from scipy import stats

from analysis.apa import ci_text, number
from analysis.report import Section
from study.design.heuristic import STRATEGIES, nearness_ranks
from study.design.scenario_file import ScenarioSet
from study.scoring import ranking_taus

NEARNESS_FILE = "nearness_baseline.csv"

COLUMNS = ("participant", "condition", "scenario_id", "object_ids", "importance", "tau")
"""The analysed trials' columns this needs."""

STRATEGY_NAMES = {"path": "nearest to the drive", "halt": "nearest to the robot at the halt"}
"""How the report names each strategy."""


@dataclass(frozen=True)
class Nearness:
    """The per-condition table (:func:`beside_participants`; None: no trial could be scored)
    and the notes on trials left out."""

    table: pd.DataFrame | None
    notes: tuple[str, ...]


def strategy_taus(
    trials: pd.DataFrame, set_of: Mapping[str, ScenarioSet | None]
) -> tuple[pd.DataFrame, list[str]]:
    """Per trial, ``path_tau`` and ``halt_tau`` beside the participant's ``tau``.

    ``set_of`` maps each participant to the scenario set its session recorded
    (None: not at hand); such trials, and trials whose scenario id the set
    lacks, are dropped and counted in the notes.
    """
    rows, missing, unknown = [], 0, 0
    for trial in trials[list(COLUMNS)].itertuples(index=False):
        scenarios = set_of.get(str(trial.participant))
        if scenarios is None:
            missing += 1
            continue
        try:
            scenario = scenarios.by_id(str(trial.scenario_id))
        except KeyError:
            unknown += 1
            continue
        baseline = scenario.nearness()
        ids = scenario.scene.obstacle_ids
        importance = np.asarray(trial.importance, dtype=float)
        object_ids = [str(i) for i in cast(Sequence[str], trial.object_ids)]
        row = {"participant": trial.participant, "condition": trial.condition, "tau": trial.tau}
        for strategy in STRATEGIES:
            distance = dict(zip(ids, baseline.distance(strategy), strict=True))
            ranks = nearness_ranks([distance[i] for i in object_ids])
            row[f"{strategy}_tau"] = float(ranking_taus(ranks, importance)[0])
        rows.append(row)
    notes = []
    if missing:
        notes.append(
            f"nearness baseline: {missing} trial(s) left out, their session's scenario set is "
            "not at hand (pass the file it was recorded with: --scenarios FILE)"
        )
    if unknown:
        notes.append(f"nearness baseline: {unknown} trial(s) name a scenario their set lacks")
    columns = ["participant", "condition", "tau", *(f"{s}_tau" for s in STRATEGIES)]
    return pd.DataFrame(rows, columns=columns), notes


def beside_participants(per_trial: pd.DataFrame, conditions: Sequence[str]) -> pd.DataFrame:
    """One row per condition (in ``conditions`` order): participants' tau beside the strategies'."""
    taus = ["tau", *(f"{s}_tau" for s in STRATEGIES)]
    scored = per_trial.dropna(subset=taus)
    cells = scored.groupby(["condition", "participant"], sort=False)[taus].mean().reset_index()
    rows = []
    for condition in conditions:
        cell = cells[cells["condition"] == condition]
        row: dict[str, object] = {
            "condition": condition,
            "participants": len(cell),
            "trials": int((scored["condition"] == condition).sum()),
            **{name: _mean(cell[name]) for name in taus},
        }
        for strategy in STRATEGIES:
            difference = (cell["tau"] - cell[f"{strategy}_tau"]).to_numpy(float)
            low, high = _t_interval(difference)
            row.update(
                {
                    f"minus_{strategy}": _mean(difference),
                    f"minus_{strategy}_ci_low": low,
                    f"minus_{strategy}_ci_high": high,
                    f"beat_{strategy}": int((difference > 0).sum()),
                }
            )
        rows.append(row)
    return pd.DataFrame(rows)


def nearness_baseline(
    trials: pd.DataFrame,
    sessions: pd.DataFrame,
    conditions: Sequence[str],
    sets_by_hash: Mapping[str, ScenarioSet],
) -> Nearness:
    """The comparison for the analysed ``trials``, each session's set found by its hash."""
    hash_of = dict(zip(sessions["participant"], sessions["scenario_set_hash"], strict=True))
    per_trial, notes = strategy_taus(trials, {p: sets_by_hash.get(h) for p, h in hash_of.items()})
    table = None if per_trial.empty else beside_participants(per_trial, conditions)
    return Nearness(table, tuple(notes))


def _tau_text(value: float) -> str:
    """A tau: two decimals, no leading zero (it cannot exceed 1)."""
    return number(value, bounded=True)


def _strategy_cells(row: Any, strategy: str) -> list[str]:
    difference = getattr(row, f"minus_{strategy}")
    low, high = (getattr(row, f"minus_{strategy}_ci_{end}") for end in ("low", "high"))
    interval = ci_text(low, high)  # a difference of taus can exceed 1: leading zeros
    return [
        _tau_text(getattr(row, f"{strategy}_tau")),
        f"{number(difference)} {interval}",
        f"{getattr(row, f'beat_{strategy}')} of {row.participants}",
    ]


def table_rows(table: pd.DataFrame) -> list[list[str]]:
    """The printed table: a header row, then one row per condition."""
    head = ["condition", "trials", "participants τ"]
    for strategy in STRATEGIES:
        head += [f"{strategy} τ", f"minus {strategy} [95% CI]", f"beat {strategy}"]
    rows = [head]
    for row in _records(table):
        cells = [str(row.condition), str(row.trials), _tau_text(row.tau)]
        for strategy in STRATEGIES:
            cells += _strategy_cells(row, strategy)
        rows.append(cells)
    return rows


EXPLANATION = (
    "Kendall's τ of two rankings that need no display, on the same trials as the "
    "participants': "
    + "; ".join(f"{s}: {name}" for s, name in STRATEGY_NAMES.items())
    + " is most important. Means of per-participant means; minus: participants' τ minus "
    "the strategy's, mean over participants with its 95% t interval; beat: participants "
    "whose mean τ in the condition is higher than the strategy's."
)


def nearness_markdown(table: pd.DataFrame) -> str:
    """The ``results.md`` section's body: the explanation and the table."""
    rows = table_rows(table)
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return EXPLANATION + "\n\n" + "\n".join(lines) + "\n"


def nearness_section(table: pd.DataFrame) -> Section:
    """The report's section with the same table."""
    return Section(
        "Participants and the nearness heuristic",
        (EXPLANATION,),
        (("Participants' τ beside ranking by nearness, per condition.", table_rows(table), []),),
    )


def summary_lines(table: pd.DataFrame) -> list[str]:
    """``XAI: tau .41 over 288 trials vs path .18 (+0.23 [0.15, 0.31], 20 of 24 beat it) ..``."""
    lines = []
    for row in _records(table):
        parts = []
        for strategy in STRATEGIES:
            tau, difference, beat = _strategy_cells(row, strategy)
            parts.append(f"{strategy} {tau} ({difference}, {beat} beat it)")
        lines.append(
            f"{row.condition}: tau {_tau_text(row.tau)} over {row.trials} trials vs "
            + ", ".join(parts)
        )
    return lines


def _records(table: pd.DataFrame) -> list[Any]:
    """The table's rows as named tuples (their fields typed loosely)."""
    return list(table.itertuples(index=False))


def _mean(values: pd.Series | np.ndarray) -> float:
    array = np.asarray(values, dtype=float)
    return float(array.mean()) if len(array) else float("nan")


def _t_interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """The t interval of the mean of ``values`` (NaN with fewer than 2)."""
    if len(values) < 2:
        return float("nan"), float("nan")
    half = stats.t.ppf((1 + level) / 2, len(values) - 1) * stats.sem(values)
    mean = float(values.mean())
    return mean - float(half), mean + float(half)
