"""``xvr xai``: the attribution figures of the paper from the shipped policy.

``xvr xai figures`` drives the policy through seeded study-like random worlds
or the study's scenarios (:mod:`study.xai.sampling`), explains every step
and writes, in ``--out``:

- ``attribution_distribution.{png,pdf}``: paper Fig. 5 (a: raw lidar and
  goal g, log counts; b: g*);
- ``example_scenes.{png,pdf}``: paper Fig. 6 (robot facing right, rays
  coloured by g*);
- ``attributions.npz``: the per-step arrays behind the figures;
- ``summary.json``: policy hash, seed, counts and attribution statistics.

``xvr xai stability`` drives every scenario of a scenario file and measures
how robust its ground truth is (:mod:`study.xai.stability`), writing
``stability.{json,csv,png,pdf}`` in ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from study import data_root
from study.common_cli import add_policy_option
from study.errors import StudyError


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser("xai", help="attribution figures (paper Fig. 5 and 6)")
    commands = parser.add_subparsers(dest="xai_command", metavar="XAI_COMMAND", required=True)
    figures = commands.add_parser(
        "figures", help="attribution distribution and example scenes from policy drives"
    )
    figures.add_argument(
        "--out", type=Path, default=None, help="output folder (default: reports/xai)"
    )
    _add_policy_options(figures)
    figures.add_argument(
        "--scenarios",
        action="store_true",
        help="drive the study's 48 scenarios instead of random worlds",
    )
    figures.add_argument(
        "--scenario-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="scenario file for --scenarios (default: the shipped set)",
    )
    figures.add_argument("--episodes", type=int, default=500, help="random drives (default 500)")
    figures.add_argument(
        "--steps", type=int, default=None, help="steps per drive (default: the protocol's drive)"
    )
    figures.add_argument("--examples", type=int, default=4, help="example scenes (default 4)")
    figures.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    figures.set_defaults(func=run_figures)

    stability = commands.add_parser(
        "stability",
        help="how robust each scenario's ground truth is to 2 cm / 2 deg moves of the robot, "
        "and its stability radius",
    )
    stability.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: reports/xai/stability)",
    )
    _add_policy_options(stability)
    stability.add_argument(
        "--scenario-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="scenario file (default: the shipped set)",
    )
    stability.add_argument(
        "--position-cm",
        type=float,
        default=2.0,
        help="position step of the grid (default 2 cm, the generation gate)",
    )
    stability.add_argument(
        "--yaw-deg", type=float, default=2.0, help="heading step of the grid (default 2 deg)"
    )
    stability.add_argument(
        "--method",
        choices=("vanilla_gradient", "smoothgrad", "integrated_gradients"),
        default=None,
        help="attribution method (default: the protocol's, vanilla_gradient)",
    )
    stability.add_argument("--noise-sd", type=float, default=None, help="smoothgrad noise SD")
    stability.add_argument("--samples", type=int, default=None, help="smoothgrad samples")
    stability.add_argument("--steps", type=int, default=None, help="integrated-gradients steps")
    stability.add_argument(
        "--only", nargs="+", default=None, metavar="ID", help="only these scenario ids"
    )
    stability.set_defaults(func=run_stability)

    methods = commands.add_parser(
        "methods",
        help="compare vanilla_gradient, smoothgrad and integrated_gradients on a scenario file",
    )
    methods.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: reports/xai/methods)",
    )
    _add_policy_options(methods)
    methods.add_argument(
        "--scenario-file", type=Path, default=None, metavar="FILE", help="scenario file"
    )
    methods.add_argument(
        "--only", nargs="+", default=None, metavar="ID", help="only these scenario ids"
    )
    methods.set_defaults(func=run_methods)


def _add_policy_options(parser: argparse.ArgumentParser) -> None:
    policy = parser.add_mutually_exclusive_group()
    add_policy_option(policy)
    policy.add_argument(
        "--random-actor",
        action="store_true",
        help="use a seeded untrained actor (to try the pipeline before a policy is shipped)",
    )


def _load_actor(args: argparse.Namespace, seed: int = 0) -> tuple[Any, str]:
    """The actor and its name: a seeded random one, or the policy folder's (shipped by default)."""
    from study.policy.network import DEFAULT_POLICY_DIR, load_policy, random_actor

    if args.random_actor:
        return random_actor(seed), "random (untrained)"
    loaded = load_policy(args.policy or DEFAULT_POLICY_DIR)
    return loaded.actor, loaded.content_hash


def run_stability(args: argparse.Namespace) -> int:
    import csv

    from tqdm import tqdm

    from study.xai.errors import AttributionError
    from study.xai.figures import stability_figure
    from study.xai.live import Explainer
    from study.xai.stability import (
        GATE_RADIUS,
        PerturbationGrid,
        drive_stability,
        radius_summary,
        summarise,
    )

    try:
        grid = PerturbationGrid(args.position_cm / 100, args.yaw_deg)
    except AttributionError as exc:
        raise StudyError(f"--position-cm/--yaw-deg: {exc}") from None
    path, records = _scenario_records(args)
    actor, policy_name = _load_actor(args)
    attribution = _attribution_settings(args)
    explainer = Explainer(actor, attribution=attribution)
    drives = [
        drive_stability(explainer, s.scene, s.expected.halt_step, grid, with_radius=True)
        for s in tqdm(records, desc="scenarios", unit="scenario")
    ]
    radii = radius_summary([d.stability.radius for d in drives])
    summary = summarise(drives)
    summary["method"] = attribution.method
    summary["file_ranking_matches"] = sum(
        d.ranking == s.expected.ranking for d, s in zip(drives, records, strict=True)
    )
    out = args.out or data_root.reports() / "xai" / "stability"
    out.mkdir(parents=True, exist_ok=True)
    rows = [d.as_row() for d in drives]
    with (out / "stability.csv").open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    report = {
        "policy": policy_name,
        "attribution": dataclasses.asdict(attribution),
        "scenario_file": str(path),
        "grid": {
            "position_m": grid.position_m,
            "yaw_deg": grid.yaw_deg,
            "halt_offsets": len(grid.halt_offsets()),
            "start_offsets": len(grid.start_offsets()),
        },
        "summary": summary,
        "radius": radii,
        "scenarios": rows,
    }
    (out / "stability.json").write_text(json.dumps(report, indent=2) + "\n")
    figure = stability_figure(
        [d.scenario_id for d in drives],
        [d.stability.halt.ranking_kept for d in drives],
        [d.stability.start.ranking_kept for d in drives],
        [d.same_ranking_share for d in drives],
        halt_top_kept=[d.stability.halt.top_kept for d in drives],
        radius=[d.stability.radius for d in drives],
        radius_gate=GATE_RADIUS,
        title=_stability_title(summary, grid),
    )
    for suffix in ("png", "pdf"):
        figure.savefig(out / f"stability.{suffix}", dpi=200)
    print(_stability_title(summary, grid).replace("\n", "; "))
    print(radii)
    print(f"  -> {out}/stability.{{json,csv,png,pdf}}")
    return 0


def _scenario_records(args: argparse.Namespace) -> tuple[Path, tuple[Any, ...]]:
    from study.design import DEFAULT_SCENARIOS_PATH, load_scenarios

    path = args.scenario_file or DEFAULT_SCENARIOS_PATH
    scenarios = load_scenarios(path)
    records = (*scenarios.training, *scenarios.study)
    if args.only:
        unknown = sorted(set(args.only) - {s.id for s in records})
        if unknown:
            raise StudyError(f"--only: no scenario {unknown} in {path}")
        records = tuple(s for s in records if s.id in args.only)
    return path, records


def run_methods(args: argparse.Namespace) -> int:
    from itertools import combinations

    from tqdm import tqdm

    from study.protocol import load_protocol
    from study.xai.attribution import METHODS
    from study.xai.figures import methods_figure
    from study.xai.live import Explainer
    from study.xai.stability import (
        PerturbationGrid,
        drive_stability,
        ranking_agreement,
        summarise,
    )

    path, records = _scenario_records(args)
    actor, policy_name = _load_actor(args)
    base = load_protocol().attribution
    grid = PerturbationGrid()
    summaries: dict[str, dict[str, Any]] = {}
    rankings: dict[str, list[tuple[str, ...]]] = {}
    settings: dict[str, dict[str, Any]] = {}
    methods: tuple[str, ...] = METHODS
    for method in METHODS:
        attribution = dataclasses.replace(base, method=method)
        explainer = Explainer(actor, attribution=attribution)
        drives = [
            drive_stability(explainer, s.scene, s.expected.halt_step, grid)
            for s in tqdm(records, desc=method, unit="scenario")
        ]
        summaries[method] = summarise(drives)
        rankings[method] = [d.ranking for d in drives]
        settings[method] = dataclasses.asdict(attribution)
    agreement = {
        (a, b): ranking_agreement(rankings[a], rankings[b]) for a, b in combinations(methods, 2)
    }
    out = args.out or data_root.reports() / "xai" / "methods"
    out.mkdir(parents=True, exist_ok=True)
    table = methods_table(summaries, agreement)
    (out / "methods.md").write_text(table)
    report = {
        "policy": policy_name,
        "scenario_file": str(path),
        "settings": settings,
        "summaries": summaries,
        "agreement": [{"methods": list(k), **v} for k, v in agreement.items()],
    }
    (out / "methods.json").write_text(json.dumps(report, indent=2) + "\n")
    figure = methods_figure(summaries, agreement)
    for suffix in ("png", "pdf"):
        figure.savefig(out / f"methods.{suffix}", dpi=200)
    print(table)
    print(f"  -> {out}/methods.{{md,json,png,pdf}}")
    return 0


def methods_table(
    summaries: dict[str, dict[str, Any]], agreement: dict[tuple[str, str], dict[str, float]]
) -> str:
    """Markdown: one row per method (stability, flicker), then the pairwise agreement."""
    lines = [
        "| method | halt: ranking changed | halt: top changed | halt: always kept | "
        "start: ranking changed | start: always kept | consecutive steps same ranking |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for method, s in summaries.items():
        n = s["scenarios"]
        lines.append(
            f"| {method} | {s['halt_ranking_changed']:.0%} | {s['halt_top_changed']:.0%} | "
            f"{s['halt_all_kept']} of {n} | {s['start_ranking_changed']:.0%} | "
            f"{s['start_all_kept']} of {n} | {s['same_ranking_share']:.0%} |"
        )
    lines += [
        "",
        "| methods | same full ranking | same top object | mean tau |",
        "| --- | --- | --- | --- |",
    ]
    for (a, b), result in agreement.items():
        lines.append(
            f"| {a} / {b} | {result['same_ranking']:.0%} | {result['same_top']:.0%} | "
            f"{result['mean_tau']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def _attribution_settings(args: argparse.Namespace) -> Any:
    """The protocol's attribution settings with the command line's overrides, validated."""
    from study.protocol import load_protocol

    settings = load_protocol().attribution
    overrides = {
        key: getattr(args, key)
        for key in ("method", "noise_sd", "samples", "steps")
        if getattr(args, key) is not None
    }
    settings = dataclasses.replace(settings, **overrides)
    if settings.noise_sd <= 0 or settings.samples < 1 or settings.steps < 1:
        raise StudyError("--noise-sd must be > 0, --samples and --steps at least 1")
    return settings


def _stability_title(summary: dict[str, Any], grid: Any) -> str:
    n = summary["scenarios"]
    return (
        f"{summary.get('method', 'vanilla_gradient')}: {n} scenarios; halt pose moved by "
        f"{len(grid.halt_offsets())} grid points "
        f"(+-{grid.position_m * 100:g} cm, +-{grid.yaw_deg:g} deg): full ranking changed in "
        f"{summary['halt_ranking_changed']:.0%}, top object in {summary['halt_top_changed']:.0%}, "
        f"{summary['halt_all_kept']} of {n} always kept\n"
        f"start pose moved ({len(grid.start_offsets())} one-axis moves): ranking changed in "
        f"{summary['start_ranking_changed']:.0%}, {summary['start_all_kept']} of {n} always kept\n"
        f"consecutive steps same ranking {summary['same_ranking_share']:.0%}; "
        f"saturated halts (a_v > 0.9999) {summary['saturated_halts']} of {n}"
    )


def run_figures(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from study.protocol import load_protocol
    from study.xai.figures import (
        ExamplePanel,
        attribution_distribution_figure,
        example_scene_figure,
    )
    from study.xai.live import Explainer
    from study.xai.sampling import in_robot_frame, rollout_attributions, study_like_scene

    for name in ("episodes", "examples"):
        if getattr(args, name) < 1:
            raise StudyError(f"--{name} must be at least 1, got {getattr(args, name)}")
    if args.steps is not None and args.steps < 1:
        raise StudyError(f"--steps must be at least 1, got {args.steps}")
    actor, policy_name = _load_actor(args, args.seed)
    explainer = Explainer(actor)
    steps = args.steps or load_protocol().timing.drive_steps
    if args.scenarios:
        from study.design import DEFAULT_SCENARIOS_PATH, load_scenarios

        path = args.scenario_file or DEFAULT_SCENARIOS_PATH
        scenes = [in_robot_frame(s.scene) for s in load_scenarios(path).study]
        source = f"study scenarios {path}"
    else:
        scenes = [study_like_scene(args.seed, episode) for episode in range(args.episodes)]
        source = f"random study-like worlds, seed {args.seed}"
    sample = rollout_attributions(
        explainer,
        scenes,
        steps=steps,
        progress=lambda scenes: tqdm(scenes, desc="drives", unit="drive"),
    )
    out = args.out or data_root.reports() / "xai"
    out.mkdir(parents=True, exist_ok=True)
    distribution = attribution_distribution_figure(sample.g_lidar, sample.g_goal, sample.g_star)
    panels = []
    for episode, scene in enumerate(scenes[: args.examples]):
        first = int(np.flatnonzero(sample.episode == episode)[0])
        panels.append(ExamplePanel(scene, scene.start, sample.g_star[first], title=scene.id))
    examples = example_scene_figure(panels, settings=explainer.settings)
    written = []
    for figure, stem in ((distribution, "attribution_distribution"), (examples, "example_scenes")):
        for suffix in ("png", "pdf"):
            path = out / f"{stem}.{suffix}"
            figure.savefig(path, dpi=200)
            written.append(path)
    np.savez_compressed(
        out / "attributions.npz",
        **{name: getattr(sample, name) for name in sample.__dataclass_fields__},
    )
    summary = {
        "policy": policy_name,
        "worlds": source,
        "drives": len(scenes),
        "steps_per_drive": steps,
        "states": len(sample),
        "degenerate_states": int(sample.degenerate.sum()),
        "lidar_g": _describe(sample.g_lidar),
        "goal_g": _describe(sample.g_goal),
        "g_star": _describe(sample.g_star),
        "g_star_mean_by_sector": [round(float(m), 4) for m in sample.g_star.mean(axis=0)],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"{len(sample)} states from {len(scenes)} drives "
        f"({summary['degenerate_states']} degenerate) -> {out}/"
    )
    for path in written:
        print(f"  {path}")
    return 0


def _describe(values: object) -> dict[str, float]:
    import numpy as np

    array = np.asarray(values, dtype=float).ravel()
    return {
        "mean": float(array.mean()),
        "median": float(np.median(array)),
        "min": float(array.min()),
        "max": float(array.max()),
        "fraction_positive": float((array > 0).mean()),
    }
