"""Writing :class:`~analysis.pipeline.Results` to an output folder.

Layout of ``OUT/`` (docs/analysis.md)::

    results.md                        the results in APA-style sentences
    report.pdf                        everything below, typeset
    table1_ranking_anova.{csv,tex,md}
    table2_questionnaire_anova.{csv,tex,md}
    descriptives_*.csv|md, survey_items.csv, reliability.csv
    ranking_cells.csv, questionnaire_cells.csv, trial_scores.csv
    exclusions.csv, attention_checks.csv, demographics.csv, freeform.csv,
    comparison_with_paper.csv
    figures/{ranking,survey,attribution_distribution,example_scenes}.{pdf,png}
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import figures, tables
from analysis.anova import AnovaResult
from analysis.apa import apa_f, apa_m_sd, no_leading_zero
from analysis.pipeline import Results
from analysis.published import comparison
from analysis.report import Section, build_report
from study.nav.geometry import Pose, Scene
from study.protocol import Protocol
from study.xai.figures import ExamplePanel, attribution_distribution_figure, example_scene_figure
from study.xai.sampling import in_robot_frame

ScenarioLookup = Callable[[str], Scene | None]
EXAMPLE_SCENES = 4
REPORT_MAX_ROWS = 120
"""Longer per-participant lists stay in their CSV files; the report points to them."""


@dataclass(frozen=True)
class Written:
    """What :func:`write_outputs` wrote, and what it could not make (with the reason)."""

    files: tuple[Path, ...]
    skipped: tuple[str, ...]


def write_outputs(
    results: Results,
    out: Path,
    protocol: Protocol,
    *,
    scenario_lookup: ScenarioLookup | None = None,
    report: bool = True,
    step: Callable[[str], None] = lambda _: None,
) -> Written:
    """Write every table, figure, ``results.md`` and (unless ``report=False``) ``report.pdf``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    files: list[Path] = []
    skipped: list[str] = []
    step("tables")
    t1 = tables.table_one(results.ranking_anova)
    t2 = tables.table_two(results.questionnaire_anovas, [m.label for m in results.measures])
    for stem, table in (("table1_ranking_anova", t1), ("table2_questionnaire_anova", t2)):
        files += _write_table(out / stem, table)
    csvs = {
        "descriptives_ranking": results.ranking_by_condition,
        "descriptives_ranking_xai": results.ranking_by_xai,
        "descriptives_questionnaire": results.questionnaire_by_condition,
        "survey_items": results.items_by_condition,
        "ranking_cells": results.ranking_cells,
        "questionnaire_cells": results.questionnaire_cells,
        "trial_scores": _trial_scores(results.trials),
        "exclusions": results.exclusions,
        "attention_checks": results.attention,
        "demographics": results.demographics,
        "freeform": results.freeform,
        "comparison_with_paper": comparison(results),
        "reliability": pd.DataFrame(
            [
                {
                    "scale": "SIPA",
                    "alpha": results.alpha[0],
                    "ci95_low": results.alpha[1][0],
                    "ci95_high": results.alpha[1][1],
                }
            ]
        ),
    }
    for stem, frame in csvs.items():
        path = out / f"{stem}.csv"
        frame.to_csv(path, index=False)
        files.append(path)
    step("figures")
    figure_paths = {
        "ranking": figures.save_figure(
            figures.ranking_figure(results.ranking_by_condition), out / "figures" / "ranking"
        ),
        "survey": figures.save_figure(
            figures.survey_figure(
                results.items_by_condition,
                protocol.questionnaire.scale,
                protocol.questionnaire.reverse_coded,
            ),
            out / "figures" / "survey",
        ),
    }
    g_star = np.zeros((0, protocol.lidar.sectors))
    if results.steps is not None and results.steps.num_rows:
        g = figures.step_vectors(results.steps, "g")
        g_star = figures.step_vectors(results.steps, "g_star")
        lidar = protocol.lidar.sectors
        figure_paths["attribution_distribution"] = figures.save_figure(
            attribution_distribution_figure(g[:, :lidar], g[:, lidar:], g_star),
            out / "figures" / "attribution_distribution",
        )
    else:
        skipped.append("attribution distribution: no recorded steps")
    panels, why_not = _example_panels(results, g_star, scenario_lookup)
    if panels:
        figure_paths["example_scenes"] = figures.save_figure(
            example_scene_figure(panels), out / "figures" / "example_scenes"
        )
    else:
        skipped.append(f"example scenes: {why_not}")
    for paths in figure_paths.values():
        files += paths
    sentences = results_sentences(results)
    path = out / "results.md"
    path.write_text(_results_markdown(results, sentences, t1, t2, skipped), encoding="utf-8")
    files.append(path)
    if report:
        step("report")
        sections = _report_sections(results, sentences, t1, t2, figure_paths, skipped)
        files.append(build_report(out / "report.pdf", f"Study {results.study}: results", sections))
    return Written(tuple(files), tuple(skipped))


def results_sentences(results: Results) -> dict[str, list[str]]:
    """The results paragraphs (ranking, questionnaire, sample), APA style, from the numbers."""
    ranking = results.ranking_anova
    by_xai = {level: (m, sd) for level, m, sd in _rows(results.ranking_by_xai, "level", "M", "SD")}
    text = [
        f"N = {ranking.n} of {results.n_loaded} recorded participants entered the ranking "
        f"analysis. A two-way repeated-measures ANOVA (XAI × Lidar) on each participant's mean "
        f"Kendall's τ per condition {_effects_clause(ranking)}."
    ]
    if {True, False} <= set(by_xai):
        text.append(
            f"Participants ranked with XAI at {apa_m_sd(*by_xai[True])} "
            f"and without XAI at {apa_m_sd(*by_xai[False])}."
        )
    by_condition = results.ranking_by_condition
    text.append(
        "Per condition: "
        + "; ".join(
            f"{c} {apa_m_sd(m, sd)}" for c, m, sd in _rows(by_condition, "condition", "M", "SD")
        )
        + "."
    )
    questionnaire = []
    alpha, (low, high) = results.alpha
    questionnaire.append(
        f"Cronbach's α of the SIPA items (after reverse coding) was {no_leading_zero(alpha, 2)} "
        f"(95 % CI [{no_leading_zero(low, 2)}, {no_leading_zero(high, 2)}])."
    )
    for measure, anova in zip(results.measures, results.questionnaire_anovas, strict=True):
        rows = results.questionnaire_by_condition
        rows = rows[rows["measure"] == measure.label]
        questionnaire.append(
            f"{measure.label} (N = {anova.n}): the rmANOVA {_effects_clause(anova)}. "
            + "; ".join(
                f"{c} {apa_m_sd(m, sd, 1)}" for c, m, sd in _rows(rows, "condition", "M", "SD")
            )
            + "."
        )
    return {"Ranking": text, "Questionnaire": questionnaire, "Sample": [_sample_sentence(results)]}


def _effects_clause(anova: AnovaResult) -> str:
    parts = []
    for effect, df1, df2, f, p, np2 in _rows(anova.table, "effect", "df1", "df2", "F", "p", "np2"):
        kind = "interaction" if "×" in effect else "main effect"
        significant = "a significant" if p < tables.ALPHA else "no significant"
        parts.append(f"{significant} {kind} of {effect}, {apa_f(int(df1), int(df2), f, p, np2)}")
    listed = "; ".join(parts[:-1]) + "; and " + parts[-1] if len(parts) > 1 else parts[0]
    return f"showed {listed}"


def _sample_sentence(results: Results) -> str:
    d = results.demographics
    n = int(d.loc[d["field"] == "participants", "value"].iloc[0])
    parts = [f"N = {n} analysed participants"]
    gender = d[(d["field"] == "gender") & (d["value"] > 0)]
    if len(gender):
        parts[0] += (
            " (gender: "
            + ", ".join(f"{s} {int(v)}" for s, v in _rows(gender, "statistic", "value"))
            + ")"
        )
    for field in d.loc[d["statistic"] == "M", "field"].unique():
        rows = d[d["field"] == field].set_index("statistic")["value"]
        label = d.loc[d["field"] == field, "label"].iloc[0]
        parts.append(f"{label}: M = {rows['M']:.1f} (SD = {rows['SD']:.1f})")
    return "; ".join(parts) + "."


def _rows(frame: pd.DataFrame, *columns: str) -> list[list[Any]]:
    """The values of ``columns``, row by row, as plain Python objects."""
    rows: list[list[Any]] = frame[list(columns)].to_numpy().tolist()
    return rows


def _write_table(stem: Path, table: pd.DataFrame) -> list[Path]:
    paths = [stem.with_suffix(".csv"), stem.with_suffix(".tex"), stem.with_suffix(".md")]
    table.to_csv(paths[0], index=False)
    paths[1].write_text(tables.to_latex(table), encoding="utf-8")
    paths[2].write_text(tables.to_markdown(table), encoding="utf-8")
    return paths


def _trial_scores(trials: pd.DataFrame) -> pd.DataFrame:
    columns = [
        "participant",
        "block",
        "trial_in_block",
        "trial_index",
        "attempt",
        "condition",
        "xai",
        "lidar",
        "scenario_id",
        "tau",
        "tau_recorded",
        "response_time_s",
        "revisions",
    ]
    frame = trials[[c for c in columns if c in trials]].copy()
    frame["ranking"] = trials["ranking"].map(lambda r: " ".join(r))
    frame["importance"] = trials["importance"].map(lambda v: " ".join(f"{x:.4f}" for x in v))
    return frame


def _example_panels(
    results: Results, g_star: np.ndarray, lookup: ScenarioLookup | None
) -> tuple[list[ExamplePanel], str]:
    """The halt state of the first analysed trial of each condition, robot facing right."""
    if lookup is None:
        return [], "no scenario set to look the recorded scenario ids up in"
    if results.steps is None or not results.steps.num_rows:
        return [], "no recorded steps"
    trials = results.trials.sort_values(["participant", "trial_index"])
    picks = trials.groupby("condition", sort=False).head(1).head(EXAMPLE_SCENES)
    steps = results.steps.select(
        ["participant", "trial_index", "attempt", "step", "x", "y", "yaw"]
    ).to_pandas()
    panels = []
    for pick in picks.itertuples():
        scene = lookup(str(pick.scenario_id))
        if scene is None:
            continue
        mask = (
            (steps["participant"] == pick.participant)
            & (steps["trial_index"] == pick.trial_index)
            & (steps["attempt"] == pick.attempt)
        ).to_numpy()
        if not mask.any():
            continue
        last = int(np.flatnonzero(mask)[steps.loc[mask, "step"].to_numpy().argmax()])
        pose = Pose(
            float(steps.at[last, "x"]), float(steps.at[last, "y"]), float(steps.at[last, "yaw"])
        )
        title = f"{pick.participant} {pick.scenario_id} ({pick.condition}), τ = {pick.tau:.2f}"
        halted = in_robot_frame(replace(scene, start=pose))
        panels.append(ExamplePanel(halted, halted.start, g_star[last], title))
    if not panels:
        return [], "none of the recorded scenario ids is in the scenario set"
    return panels, ""


def _results_markdown(
    results: Results,
    sentences: dict[str, list[str]],
    t1: pd.DataFrame,
    t2: pd.DataFrame,
    skipped: list[str],
) -> str:
    lines = [f"# Results: {results.study}", ""]
    for heading, paragraphs in sentences.items():
        lines += [f"## {heading}", "", *[p + "\n" for p in paragraphs]]
    lines += [
        "## Table I: ranking rmANOVA",
        "",
        tables.to_markdown(t1),
        "## Table II: questionnaire rmANOVAs",
        "",
        tables.to_markdown(t2),
        "## Ranking descriptives (Kendall's τ per condition)",
        "",
        tables.descriptives_markdown(results.ranking_by_condition, "condition"),
        "## Exclusions",
        "",
        _exclusion_summary(results) + "\n",
        "## Comparison with the paper's published values (for orientation only)",
        "",
        _comparison_markdown(comparison(results)),
    ]
    if results.notes or skipped:
        lines += ["## Notes", "", *[f"- {n}" for n in (*results.notes, *skipped)], ""]
    return "\n".join(lines)


def _comparison_markdown(frame: pd.DataFrame) -> str:
    lines = ["| quantity | published | this study |", "| --- | --- | --- |"]
    lines += [f"| {q} | {p:.2f} | {s:.2f} |" for q, p, s in _rows(frame, *frame.columns)]
    return "\n".join(lines) + "\n"


def _exclusion_summary(results: Results) -> str:
    e = results.exclusions
    if e.empty:
        return "Nothing was excluded."
    summary = e.groupby(["stage", "reason"])["count"].agg(["sum", "size"]).reset_index()
    return "\n".join(
        f"- {stage}: {reason}: {int(total)} ({int(n)} participant(s))"
        for stage, reason, total, n in _rows(summary, "stage", "reason", "sum", "size")
    )


def _report_sections(
    results: Results,
    sentences: dict[str, list[str]],
    t1: pd.DataFrame,
    t2: pd.DataFrame,
    figure_paths: dict[str, list[Path]],
    skipped: list[str],
) -> list[Section]:
    def anova_rows(table: pd.DataFrame) -> tuple[list[list[str]], list[bool]]:
        grouped = "measure" in table
        head = (["Item/Scale"] if grouped else []) + ["Predictor", "df_n", "df_d", "F", "p", "ηp²"]
        rows = [head]
        for i, (_, row) in enumerate(table.iterrows()):
            first = not grouped or i == 0 or table["measure"].iloc[i - 1] != row["measure"]
            rows.append(
                ([str(row["measure"]) if first else ""] if grouped else [])
                + tables.display_cells(row)
            )
        return rows, (table["p"] < tables.ALPHA).tolist()

    def describe_rows(frame: pd.DataFrame, first: str) -> list[list[str]]:
        return [[first, "M", "SD", "SE", "n"]] + [
            [str(r[first]), f"{r.M:.2f}", f"{r.SD:.2f}", f"{r.SE:.2f}", str(int(r.n))]
            for _, r in frame.iterrows()
        ]

    figure = {name: paths[0] for name, paths in figure_paths.items()}
    captions = {
        "ranking": "Object ranking performance per condition: Kendall's τ, M and SD.",
        "survey": "Questionnaire items Q1-Q8, raw answers, M and SE per condition; "
        "(r) reverse-coded.",
        "attribution_distribution": "Attribution distribution over the recorded steps: (a) raw "
        "gradients of the lidar (blue) and goal (red) state entries, log counts; (b) g*.",
        "example_scenes": "Example scenes at the halt: robot facing right, min-pooled rays "
        "coloured by g*.",
    }
    t1_rows, t1_bold = anova_rows(t1)
    t2_rows, t2_bold = anova_rows(t2)
    q_desc = results.questionnaire_by_condition.assign(
        row=lambda f: f["measure"] + " / " + f["condition"].astype(str)
    )
    columns = ["stage", "participant", "reason", "count"]
    exclusions: list[list[str]] = [columns] + [
        [str(v) for v in row] for row in _rows(results.exclusions, *columns)
    ]
    published_rows = [["quantity", "published", "this study"]] + [
        [str(q), f"{p:.2f}", f"{s:.2f}"]
        for q, p, s in _rows(comparison(results), "quantity", "published", "this study")
    ]
    d = results.demographics
    demo_rows = [["field", "statistic", "value"]] + [
        [str(field), str(stat), f"{value:.2f}" if stat in ("M", "SD") else f"{int(value)}"]
        for field, stat, value in _rows(d, "field", "statistic", "value")
    ]
    sections = [
        Section(
            "Ranking",
            tuple(sentences["Ranking"]),
            (
                ("Table I: rmANOVA of the ranking performance (Kendall's τ).", t1_rows, t1_bold),
                (
                    "Kendall's τ per condition.",
                    describe_rows(results.ranking_by_condition, "condition"),
                    [],
                ),
            ),
            tuple((captions[k], figure[k]) for k in ("ranking",) if k in figure),
        ),
        Section(
            "Questionnaire",
            tuple(sentences["Questionnaire"]),
            (
                ("Table II: rmANOVAs of the post-block questionnaire.", t2_rows, t2_bold),
                ("Questionnaire scores per condition.", describe_rows(q_desc, "row"), []),
            ),
            tuple((captions[k], figure[k]) for k in ("survey",) if k in figure),
        ),
        Section(
            "Attributions",
            (),
            (),
            tuple(
                (captions[k], figure[k])
                for k in ("attribution_distribution", "example_scenes")
                if k in figure
            ),
        ),
        Section(
            "Sample",
            (
                *sentences["Sample"],
                f"{len(results.freeform)} freeform answers are in freeform.csv for coding.",
            ),
            (("Demographics of the analysed participants.", demo_rows, []),),
        ),
        Section(
            "Exclusions and notes",
            (
                _exclusion_summary(results).replace("\n", "; "),
                *(
                    [f"{len(exclusions) - 1} exclusion rows: see exclusions.csv."]
                    if len(exclusions) > REPORT_MAX_ROWS
                    else []
                ),
                *results.notes,
                *skipped,
            ),
            (("Every exclusion.", exclusions, []),)
            if 1 < len(exclusions) <= REPORT_MAX_ROWS
            else (),
        ),
        Section(
            "Comparison with the paper",
            ("The paper's published values (de Heuvel et al.), for orientation only.",),
            (("Published and this study's values.", published_rows, []),),
        ),
    ]
    return sections
