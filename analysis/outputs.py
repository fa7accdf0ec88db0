"""Writing :class:`~analysis.pipeline.Results` to an output folder.

Layout of ``OUT/`` (docs/analysis.md)::

    results.md                        the results in APA-style sentences
    report.pdf                        everything below, typeset
    table1_ranking_anova.{csv,tex,md}           the paper's Table I
    table2_questionnaire_anova.{csv,tex,md}     the paper's Table II
    table{1,2}_*_extended.{csv,tex,md}          plus Holm p and the 90% CI of np2
    simple_effects.csv, attention_sensitivity.csv, wilcoxon_single_items.csv,
    mixed_model_coefficients.csv, mixed_model_variance.csv, timestamp_checks.csv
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
from analysis.apa import (
    ALPHA,
    apa_f,
    apa_m_sd,
    ci_text,
    format_p,
    no_leading_zero,
    number,
)
from analysis.pipeline import Results
from analysis.published import comparison
from analysis.report import Section, build_report
from analysis.robustness import SIMPLE_EFFECT_COLUMNS, holm
from study.nav.geometry import Pose, Scene
from study.protocol import Protocol
from study.xai.figures import ExamplePanel, attribution_distribution_figure, example_scene_figure
from study.xai.sampling import in_robot_frame

BOUNDARY_SHARE = 1e-6
"""A variance component below this share of the residual is reported as at its boundary."""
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
    t1x, t2x = _extended_tables(results)
    for stem, table in (
        ("table1_ranking_anova", t1),
        ("table2_questionnaire_anova", t2),
        ("table1_ranking_anova_extended", t1x),
        ("table2_questionnaire_anova_extended", t2x),
    ):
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
        "reliability": _reliability(results),
        "simple_effects": _simple_effects_frame(results),
        "attention_sensitivity": results.sensitivity,
        "wilcoxon_single_items": results.wilcoxon,
        "timestamp_checks": results.timestamps,
    }
    if results.mixed is not None:
        csvs["mixed_model_coefficients"] = results.mixed.coefficients
        csvs["mixed_model_variance"] = _variance_frame(results)
    for stem, frame in csvs.items():
        path = out / f"{stem}.csv"
        frame.to_csv(path, index=False)
        files.append(path)
    for stem, _, printed in _robustness_tables(results):
        printed_forms = ((".md", _frame_markdown(printed)), (".tex", tables.text_latex(printed)))
        for suffix, text in printed_forms:
            path = out / f"{stem}{suffix}"
            path.write_text(text, encoding="utf-8")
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
            example_scene_figure(panels, settings=protocol.nav), out / "figures" / "example_scenes"
        )
    else:
        skipped.append(f"example scenes: {why_not}")
    for paths in figure_paths.values():
        files += paths
    sentences = results_sentences(results)
    path = out / "results.md"
    path.write_text(
        _results_markdown(results, sentences, t1, t2, (t1x, t2x), skipped), encoding="utf-8"
    )
    files.append(path)
    if report:
        step("report")
        sections = _report_sections(results, sentences, t1, t2, (t1x, t2x), figure_paths, skipped)
        files.append(build_report(out / "report.pdf", f"Study {results.study}: results", sections))
    return Written(tuple(files), tuple(skipped))


def results_sentences(results: Results) -> dict[str, list[str]]:
    """The results paragraphs (ranking, questionnaire, robustness, sample), APA style.

    Statistic symbols are Markdown italics (``*F*``); the report typesets them.
    """
    ranking = results.ranking_anova
    by_xai = {level: (m, sd) for level, m, sd in _rows(results.ranking_by_xai, "level", "M", "SD")}
    if ranking.ran:
        text = [
            f"*N* = {ranking.n} of {results.n_loaded} recorded participants entered the ranking "
            "analysis. A two-way repeated-measures ANOVA (XAI × Lidar) on each participant's "
            f"mean Kendall's τ per condition {_effects_clause(ranking)}."
        ]
    else:
        text = [
            f"The ranking rmANOVA was not run: {ranking.not_run_reason}. The descriptives below "
            f"are of all {results.n_loaded} recorded participant(s)."
        ]
    text += _holm_sentence([("", ranking)], "Table I's three effects")
    text += _qualifies_sentence("Kendall's τ", ranking, results.simple_effects.get("tau"))
    if {True, False} <= set(by_xai):
        text.append(
            f"Participants ranked with XAI at {apa_m_sd(*by_xai[True])} "
            f"and without XAI at {apa_m_sd(*by_xai[False])}."
        )
    by_condition = results.ranking_by_condition
    text.append(
        "Per condition (95% CI of *M*): "
        + "; ".join(
            f"{c} {apa_m_sd(m, sd)}, {ci_text(low, high, bounded=False)}"
            for c, m, sd, low, high in _rows(
                by_condition.dropna(subset=["M"]), "condition", "M", "SD", "ci95_low", "ci95_high"
            )
        )
        + "."
    )
    questionnaire = []
    alpha, (low, high) = results.alpha
    per_condition = results.alpha_by_condition
    alpha_text = (
        f"was {no_leading_zero(alpha, 2)} (95% CI {ci_text(low, high)})"
        if np.isfinite(alpha)
        else "was not computed: it needs at least 2 answered blocks"
    )
    questionnaire.append(
        f"Cronbach's α of the SIPA items (after reverse coding, every block of the analysed "
        f"participants) {alpha_text}"
        + (
            "; per condition "
            + ", ".join(
                f"{c} {no_leading_zero(a, 2)}"
                for c, a in _rows(per_condition.dropna(subset=["alpha"]), "condition", "alpha")
            )
            if len(per_condition.dropna(subset=["alpha"]))
            else ""
        )
        + "."
    )
    for measure, anova in zip(results.measures, results.questionnaire_anovas, strict=True):
        rows = results.questionnaire_by_condition
        rows = rows[rows["measure"] == measure.label].dropna(subset=["M"])
        described = "; ".join(
            f"{c} {apa_m_sd(m, sd, 1)}, {ci_text(lo, hi, 1, bounded=False)}"
            for c, m, sd, lo, hi in _rows(rows, "condition", "M", "SD", "ci95_low", "ci95_high")
        )
        if anova.ran:
            head = f"{measure.label} (*N* = {anova.n}): the rmANOVA {_effects_clause(anova)}."
        else:
            head = f"{measure.label}: the rmANOVA was not run: {anova.not_run_reason}."
        questionnaire.append(f"{head} Per condition (95% CI of *M*): {described}.")
        questionnaire += _qualifies_sentence(
            measure.label, anova, results.simple_effects.get(measure.label)
        )
    questionnaire += _holm_sentence(
        [(m.label, a) for m, a in zip(results.measures, results.questionnaire_anovas, strict=True)],
        f"Table II's {3 * len(results.measures)} effects",
    )
    return {
        "Ranking": text,
        "Questionnaire": questionnaire,
        "Robustness": _robustness_sentences(results),
        "Sample": [_sample_sentence(results)],
    }


def _effects_clause(anova: AnovaResult) -> str:
    parts = []
    for effect, df1, df2, f, p, np2, low, high in _rows(
        anova.table, "effect", "df1", "df2", "F", "p", "np2", "np2_ci90_low", "np2_ci90_high"
    ):
        kind = "interaction" if "×" in effect else "main effect"
        significant = "a significant" if p < ALPHA else "no significant"
        statistics = apa_f(int(df1), int(df2), f, p, np2, (low, high))
        parts.append(f"{significant} {kind} of {effect}, {statistics}")
    listed = "; ".join(parts[:-1]) + "; and " + parts[-1] if len(parts) > 1 else parts[0]
    return f"showed {listed}"


def _holm_sentence(family: list[tuple[str, AnovaResult]], what: str) -> list[str]:
    """Which effects stay significant after Holm's adjustment over the table's family."""
    table = (
        pd.concat(
            [a.table.assign(measure=label) for label, a in family if a.ran], ignore_index=True
        )
        if any(a.ran for _, a in family)
        else pd.DataFrame()
    )
    if table.empty:
        return []
    table = table.assign(p_holm=holm(table["p"]))
    name = [f"{m}: {e}" if m else e for m, e in _rows(table, "measure", "effect")]
    table = table.assign(name=name)
    survive = table[table["p_holm"] < ALPHA]
    lost = table[(table["p"] < ALPHA) & (table["p_holm"] >= ALPHA)]
    text = f"With Holm's adjustment over {what}, "
    if survive.empty:
        text += "no effect remains significant"
    else:
        text += "the effects that remain significant are " + "; ".join(
            f"{n} (*p*Holm {format_p(p)})" for n, p in _rows(survive, "name", "p_holm")
        )
    if len(lost):
        text += "; no longer significant: " + "; ".join(
            f"{n} (*p*Holm {format_p(p)})" for n, p in _rows(lost, "name", "p_holm")
        )
    return [text + "."]


def _qualifies_sentence(label: str, anova: AnovaResult, simple: pd.DataFrame | None) -> list[str]:
    """A significant interaction qualifies the main effects; its simple effects, APA style."""
    if simple is None or not anova.ran:
        return []
    effects = "; ".join(
        f"{effect} with {at.replace(' present', '').replace(' absent', '')} "
        f"{'present' if at.endswith('present') else 'absent'}: "
        f"*M*diff = {md:.2f}, 95% CI {ci_text(low, high, bounded=False)}, "
        f"*t*({int(df)}) = {number(t)}, *p* {format_p(p)} (*p*Holm {format_p(ph)}), "
        f"*d*z = {number(dz)}"
        for effect, at, md, low, high, df, t, p, ph, dz in _rows(
            simple,
            "effect",
            "at",
            "mean_difference",
            "ci95_low",
            "ci95_high",
            "df",
            "t",
            "p",
            "p_holm",
            "dz",
        )
    )
    return [
        f"The significant XAI × Lidar interaction on {label} qualifies the main effects: each "
        f"factor's effect depends on the other. Simple effects (paired *t* tests, Holm over "
        f"the four): {effects}."
    ]


def _robustness_sentences(results: Results) -> list[str]:
    """The sensitivity to the attention check, the mixed model and the Wilcoxon tests."""
    text = []
    rule = results.attention_rule
    text.append(
        "Attention check (protocols/study.yaml, exclusion policy): a questionnaire block fails "
        f"when in at least {rule.min_failed_pairs} of the pairs of a reverse-coded item with "
        f"the other item of its subscale the two scored answers differ by "
        f"{rule.max_pair_difference} or more; {len(results.attention)} block(s) failed."
    )
    sens = results.sensitivity
    if len(sens):
        analysed, other = results.sensitivity_actions
        described = {"report": "every block kept", "exclude_block": "failing blocks excluded"}
        described["exclude_participant"] = "failing participants excluded"
        changed = sens[(sens[f"p_{analysed}"] < ALPHA) != (sens[f"p_{other}"] < ALPHA)]
        verdict = (
            "no effect changes significance"
            if changed.empty
            else "significance changes for "
            + "; ".join(
                f"{m}: {e} (*p* {format_p(a)} vs {format_p(b)})"
                for m, e, a, b in _rows(
                    changed, "measure", "predictor", f"p_{analysed}", f"p_{other}"
                )
            )
        )
        text.append(
            f"Sensitivity: every questionnaire rmANOVA as analysed ({described[analysed]}) and "
            f"with {described[other]} (attention_sensitivity.csv): {verdict}. The ranking "
            "ANOVA does not use the questionnaire and is the same under both."
        )
    mixed = results.mixed
    if mixed is not None:
        coefficients = "; ".join(
            f"{term} *b* = {b:.3f}, *SE* = {se:.3f}, *z* = {z:.2f}, *p* {format_p(p)}"
            for term, b, se, z, p in _rows(
                mixed.coefficients.iloc[1:], "term", "estimate", "SE", "z", "p"
            )
        )
        participant = mixed.variance_of("participant")
        scenario = mixed.variance_of("scenario")
        residual = mixed.variance_of("residual")
        ratio = (
            f", {scenario / participant:.1f} times the participant variance"
            if participant > BOUNDARY_SHARE * residual
            else " (the participant variance is estimated at its boundary, 0)"
        )
        text.append(
            f"Trial-level mixed model (robustness; statsmodels MixedLM, REML): τ ~ XAI × Lidar "
            f"with a random intercept per participant and a variance component per scenario, "
            f"{mixed.n_trials} trials of {mixed.n_participants} participants and "
            f"{mixed.n_scenarios} scenarios (0/1 coding, so XAI and Lidar are simple effects "
            f"at the other's absence): {coefficients}. Variance components: participant "
            f"{participant:.4f}, scenario {scenario:.4f}{ratio}, residual "
            f"{residual:.4f}."
        )
    if len(results.wilcoxon):
        text.append(
            "Ordinal robustness for the single Likert items (Wilcoxon signed-rank test of each "
            "participant's contrast score, Holm over the three per item): "
            + "; ".join(
                f"{m} {e}: *W* = {w:.1f}, *p* {format_p(p)} (*p*Holm {format_p(ph)}), "
                f"*r*rb = {r:.2f}"
                for m, e, w, p, ph, r in _rows(
                    results.wilcoxon, "measure", "effect", "W", "p", "p_holm", "rank_biserial"
                )
            )
            + "."
        )
    return text


def _sample_sentence(results: Results) -> str:
    d = results.demographics
    n = int(d.loc[d["field"] == "participants", "value"].iloc[0])
    parts = [f"*N* = {n} analysed participants"]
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
        parts.append(f"{label}: *M* = {number(rows['M'], 1)} (*SD* = {number(rows['SD'], 1)})")
    return "; ".join(parts) + "."


def _rows(frame: pd.DataFrame, *columns: str) -> list[list[Any]]:
    """The values of ``columns``, row by row, as plain Python objects."""
    rows: list[list[Any]] = frame[list(columns)].to_numpy().tolist()
    return rows


def _extended_tables(results: Results) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Tables I and II with Holm's p (over each table's family) and the 90% CI of np2."""
    labels = [m.label for m in results.measures]
    return (
        tables.extended(tables.table_one(results.ranking_anova, extra=True)),
        tables.extended(tables.table_two(results.questionnaire_anovas, labels, extra=True)),
    )


def _reliability(results: Results) -> pd.DataFrame:
    """Cronbach's alpha of SIPA over every analysed block, then within each condition."""
    alpha, (low, high) = results.alpha
    overall = pd.DataFrame(
        [{"scale": "SIPA", "condition": "all", "alpha": alpha, "ci95_low": low, "ci95_high": high}]
    )
    per_condition = results.alpha_by_condition.assign(scale="SIPA")
    return pd.concat([overall, per_condition], ignore_index=True)[
        ["scale", "condition", "alpha", "ci95_low", "ci95_high", "n"]
    ]


def _simple_effects_frame(results: Results) -> pd.DataFrame:
    frames = [t.assign(measure=m) for m, t in results.simple_effects.items()]
    if not frames:
        return pd.DataFrame(columns=["measure", *SIMPLE_EFFECT_COLUMNS])
    table = pd.concat(frames, ignore_index=True)
    return table[["measure", *SIMPLE_EFFECT_COLUMNS]]


def _variance_frame(results: Results) -> pd.DataFrame:
    assert results.mixed is not None
    variance = results.mixed.variance
    return variance.assign(share=variance["variance"] / variance["variance"].sum())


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
    extended: tuple[pd.DataFrame, pd.DataFrame],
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
        "## Tables I and II with Holm-adjusted p and the 90% CI of ηp²",
        "",
        "Holm over each table's family (Table I: 3 effects; Table II: 9).",
        "",
        tables.to_markdown(extended[0]),
        tables.to_markdown(extended[1]),
        "## Ranking descriptives (Kendall's τ per condition)",
        "",
        tables.descriptives_markdown(results.ranking_by_condition, "condition"),
    ]
    for _, title, frame in _robustness_tables(results):
        lines += [f"## {title}", "", _frame_markdown(frame)]
    lines += [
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


def _robustness_tables(results: Results) -> list[tuple[str, str, pd.DataFrame]]:
    """The added analyses as printable frames: (file stem, title, frame with text cells)."""
    found = []
    simple = _simple_effects_frame(results)
    if len(simple):
        found.append(
            (
                "simple_effects",
                "Simple effects (paired t, Holm over the four per measure)",
                pd.DataFrame(
                    {
                        "measure": simple["measure"],
                        "effect": simple["effect"] + " at " + simple["at"],
                        "n": simple["n"].astype(int).astype(str),
                        "Mdiff [95% CI]": [
                            f"{m:.2f} {ci_text(lo, hi, bounded=False)}"
                            for m, lo, hi in _rows(
                                simple, "mean_difference", "ci95_low", "ci95_high"
                            )
                        ],
                        "t(df)": [f"{number(t)} ({int(d)})" for t, d in _rows(simple, "t", "df")],
                        "p": [format_p(v).removeprefix("= ") for v in simple["p"]],
                        "p Holm": [format_p(v).removeprefix("= ") for v in simple["p_holm"]],
                        "dz": simple["dz"].map(number),
                    }
                ),
            )
        )
    sens = results.sensitivity
    if len(sens):
        a, b = results.sensitivity_actions
        found.append(
            (
                "attention_sensitivity",
                f"Sensitivity: attention check {a} vs {b}",
                pd.DataFrame(
                    {
                        "measure": sens["measure"],
                        "predictor": sens["predictor"],
                        **{
                            f"{action}: N, F, p": [
                                f"{int(n)}, {f:.2f}, {format_p(p).removeprefix('= ')}"
                                if np.isfinite(f)
                                else f"{int(n)}, –, –"
                                for n, f, p in _rows(
                                    sens, f"N_{action}", f"F_{action}", f"p_{action}"
                                )
                            ]
                            for action in (a, b)
                        },
                    }
                ),
            )
        )
    if results.mixed is not None:
        c = results.mixed.coefficients
        found.append(
            (
                "mixed_model_coefficients",
                "Mixed model: fixed effects (tau ~ XAI * Lidar, 0/1 coding)",
                pd.DataFrame(
                    {
                        "term": c["term"],
                        "b [95% CI]": [
                            f"{b:.3f} {ci_text(lo, hi, 3, bounded=False)}"
                            for b, lo, hi in _rows(c, "estimate", "ci95_low", "ci95_high")
                        ],
                        "SE": c["SE"].map(lambda v: f"{v:.3f}"),
                        "z": c["z"].map(lambda v: f"{v:.2f}"),
                        "p": [format_p(v).removeprefix("= ") for v in c["p"]],
                    }
                ),
            )
        )
        v = _variance_frame(results)
        found.append(
            (
                "mixed_model_variance",
                "Mixed model: variance components",
                pd.DataFrame(
                    {
                        "component": v["component"],
                        "variance": v["variance"].map(lambda x: f"{x:.5f}"),
                        "share": v["share"].map(lambda x: f"{x:.1%}"),
                    }
                ),
            )
        )
    w = results.wilcoxon
    if len(w):
        found.append(
            (
                "wilcoxon_single_items",
                "Wilcoxon signed-rank tests of the single items (Holm over three per item)",
                pd.DataFrame(
                    {
                        "measure": w["measure"],
                        "effect": w["effect"],
                        "n (non-zero)": [
                            f"{int(a)} ({int(b)})" for a, b in _rows(w, "n", "n_nonzero")
                        ],
                        "W": w["W"].map(lambda x: f"{x:.1f}"),
                        "p": [format_p(v).removeprefix("= ") for v in w["p"]],
                        "p Holm": [format_p(v).removeprefix("= ") for v in w["p_holm"]],
                        "r rb": w["rank_biserial"].map(lambda x: f"{x:.2f}"),
                    }
                ),
            )
        )
    rel = _reliability(results)
    found.append(
        (
            "reliability",
            "Reliability: Cronbach's α of SIPA",
            pd.DataFrame(
                {
                    "condition": rel["condition"],
                    "α [95% CI]": [
                        f"{no_leading_zero(a, 2)} {ci_text(lo, hi)}" if np.isfinite(a) else "–"
                        for a, lo, hi in _rows(rel, "alpha", "ci95_low", "ci95_high")
                    ],
                }
            ),
        )
    )
    return found


def _frame_markdown(frame: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(frame.columns) + " |", "|" + " --- |" * len(frame.columns)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in _rows(frame, *frame.columns)]
    return "\n".join(lines) + "\n"


def _comparison_markdown(frame: pd.DataFrame) -> str:
    lines = ["| quantity | published | this study |", "| --- | --- | --- |"]
    lines += [f"| {q} | {p:.2f} | {number(s)} |" for q, p, s in _rows(frame, *frame.columns)]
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
    extended: tuple[pd.DataFrame, pd.DataFrame],
    figure_paths: dict[str, list[Path]],
    skipped: list[str],
) -> list[Section]:
    def anova_rows(table: pd.DataFrame) -> tuple[list[list[str]], list[bool]]:
        grouped = "measure" in table
        rows = [tables.column_heads(table)]
        for i, (_, row) in enumerate(table.iterrows()):
            first = not grouped or i == 0 or table["measure"].iloc[i - 1] != row["measure"]
            rows.append(
                ([str(row["measure"]) if first else ""] if grouped else [])
                + tables.display_cells(row)
            )
        return rows, (table["p"] < tables.ALPHA).tolist()

    def describe_rows(frame: pd.DataFrame, first: str) -> list[list[str]]:
        return [[first, "M", "SD", "SE", "n", "95% CI"]] + [
            [
                str(r[first]),
                number(r.M),
                number(r.SD),
                number(r.SE),
                str(int(r.n)),
                ci_text(r.ci95_low, r.ci95_high, bounded=False),
            ]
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
    t1x_rows, t1x_bold = anova_rows(extended[0])
    t2x_rows, t2x_bold = anova_rows(extended[1])
    robustness_tables: tuple[tuple[str, list[list[str]], list[bool]], ...] = tuple(
        (
            title + ".",
            [list(frame.columns), *[[str(v) for v in r] for r in _rows(frame, *frame.columns)]],
            [],
        )
        for _, title, frame in _robustness_tables(results)
    )
    q_desc = results.questionnaire_by_condition.assign(
        row=lambda f: f["measure"] + " / " + f["condition"].astype(str)
    )
    columns = ["stage", "participant", "reason", "count"]
    exclusions: list[list[str]] = [columns] + [
        [str(v) for v in row] for row in _rows(results.exclusions, *columns)
    ]
    published_rows = [["quantity", "published", "this study"]] + [
        [str(q), f"{p:.2f}", number(s)]
        for q, p, s in _rows(comparison(results), "quantity", "published", "this study")
    ]
    d = results.demographics
    demo_rows = [["field", "statistic", "value"]] + [
        [str(field), str(stat), number(value) if stat in ("M", "SD") else f"{int(value)}"]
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
            "Robustness",
            tuple(sentences["Robustness"]),
            (
                (
                    "Table I with Holm-adjusted p (over its 3 effects) and the 90% CI of ηp².",
                    t1x_rows,
                    t1x_bold,
                ),
                (
                    "Table II with Holm-adjusted p (over its 9 effects) and the 90% CI of ηp².",
                    t2x_rows,
                    t2x_bold,
                ),
                *robustness_tables,
            ),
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
